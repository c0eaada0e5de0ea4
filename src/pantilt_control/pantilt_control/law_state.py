"""A control law's adapted state on disk, for a restarted controller to go on from (ROS-free).

A controller killed and restarted (a crash, a respawn, a fault test) would otherwise start from its reset
state and re-adapt: the ASC took 26–32 s to lock again at 30 dB (``docs/reliability.md``). The node saves
the law it runs every ``state_save_period_s`` (:func:`save_law_state`), and a new node with the same
``state_file`` takes the saved law (:func:`load_law_state`) when:

- it was saved by a law of the same kind built from the same parameters and model (the *fingerprint*: a
  digest of the freshly built law, so that every parameter, preset and secondary-path model counts);
- its last sample is at most ``max_age_s`` older than the new node's first sample, and not newer (time
  went back: a simulator restarted).

The law then sees the outage as a gap in its input and handles the next sample as a re-lock, as after an
occlusion. The file is a pickle: it runs code when read, so keep it where only you can write (the launch
scripts put it in a directory of their own). It is written to a temporary file and renamed, so a kill
while saving leaves the previous state whole.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ['FORMAT', 'LawState', 'LawStateError', 'fingerprint', 'load_law_state', 'save_law_state',
           'usable_age']

#: The file's format version (a file of another version is not used).
FORMAT = 1


class LawStateError(ValueError):
    """A saved state that cannot be used here (the message says why)."""


@dataclass(frozen=True)
class LawState:
    """A saved law, and what it was saved with.

    Attributes:
        kind: the law's kind (``asc``, ``avc``).
        fingerprint: :func:`fingerprint` of the law as built from its parameters, before any sample.
        stamp_s: the capture stamp of the last sample the law was fed, s (the node's clock).
        law: the law itself, as it was after that sample.
    """

    kind: str
    fingerprint: str
    stamp_s: float
    law: Any


def fingerprint(fresh_law: Any) -> str:
    """A digest of a law just built (before any sample): equal for equal parameters and models."""
    return hashlib.sha256(pickle.dumps(fresh_law, protocol=pickle.HIGHEST_PROTOCOL)).hexdigest()


def save_law_state(path: str | os.PathLike[str], state: LawState) -> int:
    """Write ``state`` to ``path`` atomically (a temporary file, then a rename); the bytes written.

    Raises:
        OSError: the file cannot be written (the previous one, if any, is left as it was).
    """
    target = Path(path)
    data = pickle.dumps({'format': FORMAT, 'kind': state.kind, 'fingerprint': state.fingerprint,
                         'stamp_s': state.stamp_s,
                         'law': pickle.dumps(state.law, protocol=pickle.HIGHEST_PROTOCOL)},
                        protocol=pickle.HIGHEST_PROTOCOL)
    tmp = target.with_name(f'.{target.name}.{os.getpid()}.tmp')
    try:
        with open(tmp, 'wb') as f:
            f.write(data)
        os.replace(tmp, target)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return len(data)


def load_law_state(path: str | os.PathLike[str], kind: str, expected_fingerprint: str) -> LawState:
    """The state saved in ``path`` for a law of ``kind`` with ``expected_fingerprint``.

    Its age is judged by the caller (:meth:`LawState.stamp_s` against its first sample), since a node's
    clock may not run yet when it starts (sim time).

    Raises:
        LawStateError: no such file, not a state file, another format, kind or fingerprint (the reason).
    """
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise LawStateError(f'{path}: no saved state') from None
    except OSError as exc:
        raise LawStateError(f'{path}: cannot be read ({exc.strerror})') from None
    try:
        header = pickle.loads(raw)
    except Exception as exc:  # a truncated or foreign file: any unpickling error
        raise LawStateError(f'{path}: not a saved law state ({type(exc).__name__})') from None
    if not isinstance(header, dict) or header.get('format') != FORMAT:
        found = header.get('format') if isinstance(header, dict) else type(header).__name__
        raise LawStateError(f'{path}: format {found!r}, {FORMAT} expected')
    if header.get('kind') != kind:
        raise LawStateError(f'{path}: saved by the {header.get("kind")} law, this node runs {kind}')
    if header.get('fingerprint') != expected_fingerprint:
        raise LawStateError(f'{path}: saved with other parameters or another model')
    stamp = header.get('stamp_s')
    if not isinstance(stamp, float) or not math.isfinite(stamp):
        raise LawStateError(f'{path}: no valid stamp ({stamp!r})')
    try:
        law = pickle.loads(header['law'])
    except Exception as exc:
        raise LawStateError(f'{path}: the law cannot be read ({type(exc).__name__})') from None
    return LawState(kind, expected_fingerprint, stamp, law)


def usable_age(state: LawState, first_stamp_s: float, max_age_s: float) -> str | None:
    """Why ``state`` is too old or from the future for a node whose first sample is ``first_stamp_s``.

    None when its last sample is 0 to ``max_age_s`` s before ``first_stamp_s``.
    """
    age = first_stamp_s - state.stamp_s
    if age <= 0.0:
        return (f'saved at {state.stamp_s:.3f} s, after this first sample ({first_stamp_s:.3f} s): '
                'time went back')
    if age > max_age_s:
        return f'{age:.1f} s old (state_max_age_s {max_age_s:g})'
    return None
