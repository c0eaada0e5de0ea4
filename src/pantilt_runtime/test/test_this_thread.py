import threading
from pathlib import Path

import pytest
from pantilt_runtime.this_thread import MAX_NAME_BYTES, name_this_thread, sharpen_this_threads_timers


def _comm(tid: int) -> str:
    return Path(f'/proc/self/task/{tid}/comm').read_text().strip()


@pytest.mark.skipif(not Path('/proc/self/task').is_dir(), reason='no /proc (not Linux)')
def test_the_kernel_sees_the_python_name_or_the_given_one_cut_to_15_bytes():
    seen = {}

    def body(name):
        seen[name] = (name_this_thread(name), _comm(threading.get_native_id()))

    for name in ('pantilt_driver', 'a-much-longer-thread-name', None):
        t = threading.Thread(target=body, args=(name,), name='python-name')
        t.start()
        t.join()
    assert seen['pantilt_driver'] == ('pantilt_driver', 'pantilt_driver')
    cut = 'a-much-longer-thread-name'[:MAX_NAME_BYTES]
    assert seen['a-much-longer-thread-name'] == (cut, cut)
    assert seen[None] == ('python-name', 'python-name')


@pytest.mark.skipif(not Path(f'/proc/{threading.get_native_id()}/timerslack_ns').exists(),
                    reason='no /proc/TID/timerslack_ns (Linux < 4.6)')
def test_sharpened_timers_have_a_slack_of_1_ns():
    seen = []

    def body():
        path = Path(f'/proc/{threading.get_native_id()}/timerslack_ns')
        before = int(path.read_text())
        sharpen_this_threads_timers()
        seen.append((before, int(path.read_text())))

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen[0][0] > 1 and seen[0][1] == 1
