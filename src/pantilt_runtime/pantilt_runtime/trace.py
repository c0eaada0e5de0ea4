"""Latency trace points: when each image passed each stage of the graph, on the host's monotonic clock.

Off unless the process starts with ``PANTILT_TRACE_DIR`` set to a directory. Then ``recorder(label)``
returns a :class:`TraceRecorder` that keeps ``(event, key, t_ns)`` rows in memory, ``t_ns`` from
``time.monotonic_ns()`` (``CLOCK_MONOTONIC``: one clock for every process on the host, so rows of the
hardware, tracker and controller processes can be joined), and writes them as CSV to
``{PANTILT_TRACE_DIR}/{label}-{pid}.csv`` when it is closed or the process exits. The key is the image's
stamp in nanoseconds, which the angles and the command's ack carry on.

``pantilt bench`` uses it to measure the live image → command latency at the two publications the bar
names (``docs/latency.md``); a node calls ``mark()`` only when its recorder is not ``None``, so tracing
off costs one attribute test per event.
"""

from __future__ import annotations

import atexit
import csv
import os
import time
from pathlib import Path

__all__ = ['ENV', 'TraceRecorder', 'read_traces', 'recorder']

#: The environment variable naming the directory the traces go to.
ENV = 'PANTILT_TRACE_DIR'

#: At most this many rows are kept per process (about 40 bytes each); later ones are counted, not kept.
MAX_ROWS = 2_000_000


class TraceRecorder:
    """Rows of ``(event, key, t_ns)`` written to ``path`` as CSV on :meth:`close` (or at exit)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: list[tuple[str, int, int]] = []
        self.dropped = 0
        self._closed = False
        atexit.register(self.close)

    def mark(self, event: str, key: int, t_ns: int | None = None) -> None:
        """Record ``event`` for ``key`` (an image stamp, ns) at ``t_ns`` (default: now, monotonic ns)."""
        if len(self.rows) >= MAX_ROWS:
            self.dropped += 1
            return
        self.rows.append((event, key, time.monotonic_ns() if t_ns is None else t_ns))

    def close(self) -> None:
        """Write the rows (once); later marks are not written."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open('w', newline='') as f:
            writer = csv.writer(f)
            writer.writerow(('event', 'key', 't_ns'))
            writer.writerows(self.rows)
            if self.dropped:
                writer.writerow(('dropped', self.dropped, 0))


def recorder(label: str, environ: dict[str, str] | None = None) -> TraceRecorder | None:
    """The process's recorder for ``label`` when ``PANTILT_TRACE_DIR`` is set, else ``None``."""
    directory = (os.environ if environ is None else environ).get(ENV)
    if not directory:
        return None
    safe = ''.join(c if c.isalnum() or c in '-_' else '_' for c in label)
    return TraceRecorder(Path(directory) / f'{safe}-{os.getpid()}.csv')


def read_traces(directory: Path) -> dict[str, dict[int, int]]:
    """Every trace file in ``directory`` merged: ``{event: {key: t_ns}}`` (the first mark of a key wins)."""
    merged: dict[str, dict[int, int]] = {}
    for path in sorted(Path(directory).glob('*.csv')):
        with path.open(newline='') as f:
            reader = csv.reader(f)
            next(reader, None)
            for row in reader:
                if len(row) != 3 or row[0] == 'dropped':
                    continue
                event, key, t_ns = row[0], int(row[1]), int(row[2])
                merged.setdefault(event, {}).setdefault(key, t_ns)
    return merged
