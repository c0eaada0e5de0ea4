"""Unit tests of the bench's image → command latency from the nodes' trace marks."""

from __future__ import annotations

import pytest

from pantilt_tools.experiment.bench import TRACE_PATH, trace_stages

MS = 1_000_000


def marks(frames: dict[int, list[int]]) -> dict[str, dict[int, int]]:
    """``{key: [t of each TRACE_PATH event]}`` as read_traces returns it."""
    out: dict[str, dict[int, int]] = {e: {} for e in TRACE_PATH}
    for key, times in frames.items():
        for event, t in zip(TRACE_PATH, times):
            if t is not None:
                out[event][key] = t
    return out


def test_latency_is_command_published_minus_image_publish_with_each_stage():
    frames = {k: [100 * MS * k + d * MS for d in (0, 1, 2, 4, 7 + k)] for k in range(1, 4)}
    got = trace_stages(marks(frames), after_ns=0, warmup=0)
    assert got['frames'] == 3
    assert got['latency_ms']['median'] == pytest.approx(9.0)
    assert got['latency_ms']['n'] == 3
    stages = list(got['stages_ms'].values())
    assert [s['median'] for s in stages] == pytest.approx([1.0, 1.0, 2.0, 5.0])


def test_only_complete_frames_after_enable_count_and_the_warm_up_is_left_out():
    frames = {k: [100 * MS * k, 100 * MS * k + k * MS, None, None, None] for k in range(6)}
    for k in range(6):
        frames[k][2:] = [100 * MS * k + k * MS] * 3
    frames[5][4] = None                               # its command never came: not counted
    got = trace_stages(marks(frames), after_ns=100 * MS, warmup=2)   # frames 0, 1 before; 2, 3 warm-up
    assert got['frames'] == 1
    assert got['latency_ms']['median'] == pytest.approx(4.0)


def test_no_frames_gives_no_figure():
    got = trace_stages({}, after_ns=0, warmup=0)
    assert got['frames'] == 0 and got['latency_ms'] == {'median': None, 'p99': None, 'n': 0}
