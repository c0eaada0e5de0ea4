"""The law's state on disk (law_state.py): round trip, refusals, age, and a law that goes on identically."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from pantilt_control.asc import ASC_PRESETS, AdaptiveSlidingController
from pantilt_control.law_state import (
    FORMAT,
    LawState,
    LawStateError,
    fingerprint,
    load_law_state,
    save_law_state,
    usable_age,
)


def run(law: AdaptiveSlidingController, start: float, frames: int) -> list[np.ndarray]:
    """Feed the law a 0.5 Hz yaw error at 10 Hz; its torques."""
    out = []
    for k in range(frames):
        t = start + 0.1 * k
        error = np.array([0.02 * np.sin(2 * np.pi * 0.5 * t), 0.004 * np.cos(2 * np.pi * 0.5 * t)])
        out.append(law.update(t, error, np.zeros(2), True).copy())
        law.after_update()
    return out


@pytest.fixture
def adapted() -> tuple[AdaptiveSlidingController, str]:
    law = AdaptiveSlidingController(ASC_PRESETS['default'])
    fp = fingerprint(law)
    run(law, 0.1, 200)
    return law, fp


def test_fingerprint_is_equal_for_equal_parameters_only():
    default = ASC_PRESETS['default']
    assert fingerprint(AdaptiveSlidingController(default)) == fingerprint(AdaptiveSlidingController(default))
    other = default.replace(eta=default.eta * 1.5)
    assert fingerprint(AdaptiveSlidingController(other)) != fingerprint(AdaptiveSlidingController(default))


def test_a_saved_law_goes_on_exactly_as_the_one_that_was_saved(tmp_path, adapted):
    law, fp = adapted
    path = tmp_path / 'asc.state'
    assert save_law_state(path, LawState('asc', fp, 20.0, law)) == path.stat().st_size
    assert [p.name for p in tmp_path.iterdir()] == ['asc.state']      # no temporary file left
    state = load_law_state(path, 'asc', fp)
    assert state.stamp_s == 20.0 and state.kind == 'asc'
    assert state.law.samples == law.samples == 200
    np.testing.assert_array_equal(np.concatenate(run(state.law, 20.1, 30)),
                                  np.concatenate(run(law, 20.1, 30)))


def test_saving_again_replaces_the_file_whole(tmp_path, adapted):
    law, fp = adapted
    path = tmp_path / 'asc.state'
    save_law_state(path, LawState('asc', fp, 20.0, law))
    run(law, 20.1, 10)
    save_law_state(path, LawState('asc', fp, 21.0, law))
    assert load_law_state(path, 'asc', fp).law.samples == 210


def test_a_failed_save_leaves_the_previous_state(tmp_path, adapted, monkeypatch):
    law, fp = adapted
    path = tmp_path / 'asc.state'
    save_law_state(path, LawState('asc', fp, 20.0, law))
    def refuse(*_args) -> None:
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr('pantilt_control.law_state.os.replace', refuse)
    with pytest.raises(OSError):
        save_law_state(path, LawState('asc', fp, 21.0, law))
    assert load_law_state(path, 'asc', fp).stamp_s == 20.0
    assert [p.name for p in tmp_path.iterdir()] == ['asc.state']


@pytest.mark.parametrize(('content', 'reason'), [
    (None, 'no saved state'),
    (b'', 'not a saved law state'),
    (b'\x80\x05garbage', 'not a saved law state'),
    (pickle.dumps([1, 2]), "format 'list'"),
    (pickle.dumps({'format': FORMAT + 1}), f'format {FORMAT + 1}'),
])
def test_files_that_are_no_state_of_this_format_are_refused_with_the_reason(tmp_path, content, reason):
    path = tmp_path / 'asc.state'
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(LawStateError, match=reason):
        load_law_state(path, 'asc', 'x')


def test_a_cut_file_is_refused(tmp_path, adapted):
    law, fp = adapted
    path = tmp_path / 'asc.state'
    save_law_state(path, LawState('asc', fp, 20.0, law))
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(LawStateError, match='not a saved law state'):
        load_law_state(path, 'asc', fp)


def test_another_kind_or_other_parameters_are_refused(tmp_path, adapted):
    law, fp = adapted
    path = tmp_path / 'asc.state'
    save_law_state(path, LawState('asc', fp, 20.0, law))
    with pytest.raises(LawStateError, match='saved by the asc law, this node runs avc'):
        load_law_state(path, 'avc', fp)
    with pytest.raises(LawStateError, match='other parameters'):
        load_law_state(path, 'asc', 'another')


@pytest.mark.parametrize(('first', 'reason'), [
    (20.5, None), (50.0, None), (50.1, '30.1 s old'), (20.0, 'time went back'), (3.0, 'time went back')])
def test_the_age_is_judged_at_the_first_sample(first, reason):
    state = LawState('asc', 'x', 20.0, None)
    why = usable_age(state, first, 30.0)
    assert (why is None) if reason is None else (reason in why)
