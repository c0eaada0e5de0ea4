"""Unit tests of pantilt_runtime.trace: off by default, rows written once, traces merged by event and key."""

from __future__ import annotations

import os
import time

from pantilt_runtime import trace


def test_off_unless_the_directory_is_set(tmp_path):
    assert trace.recorder('tracker', environ={}) is None
    assert trace.recorder('tracker', environ={trace.ENV: ''}) is None
    rec = trace.recorder('tracker', environ={trace.ENV: str(tmp_path)})
    assert rec is not None and rec.path == tmp_path / f'tracker-{os.getpid()}.csv'
    rec.close()


def test_label_is_made_a_safe_file_name(tmp_path):
    rec = trace.recorder('/ns/tracker node', environ={trace.ENV: str(tmp_path)})
    assert rec.path.name == f'_ns_tracker_node-{os.getpid()}.csv'
    rec.close()


def test_marks_are_written_once_on_close_and_read_back_merged(tmp_path):
    a = trace.TraceRecorder(tmp_path / 'sub' / 'a.csv')   # the directory is made on close
    b = trace.TraceRecorder(tmp_path / 'sub' / 'b.csv')
    before = time.monotonic_ns()
    a.mark('image_publish', 10)
    a.mark('image_publish', 20, t_ns=before + 5)
    a.mark('image_publish', 10, t_ns=1)                    # a second mark of one key: the first wins
    b.mark('command_published', 10, t_ns=before + 7)
    a.close()
    b.close()
    a.mark('image_publish', 30)                            # after close: not written
    a.close()
    merged = trace.read_traces(tmp_path / 'sub')
    assert set(merged) == {'image_publish', 'command_published'}
    assert set(merged['image_publish']) == {10, 20}
    assert before <= merged['image_publish'][10] <= time.monotonic_ns()
    assert merged['image_publish'][20] == before + 5
    assert merged['command_published'] == {10: before + 7}


def test_rows_beyond_the_limit_are_counted_not_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(trace, 'MAX_ROWS', 2)
    rec = trace.TraceRecorder(tmp_path / 'r.csv')
    for k in range(5):
        rec.mark('e', k, t_ns=k)
    rec.close()
    assert rec.dropped == 3
    assert trace.read_traces(tmp_path) == {'e': {0: 0, 1: 1}}
    assert (tmp_path / 'r.csv').read_text().splitlines()[-1] == 'dropped,3,0'


def test_an_empty_or_missing_directory_reads_as_no_traces(tmp_path):
    assert trace.read_traces(tmp_path) == {}
    assert trace.read_traces(tmp_path / 'missing') == {}
