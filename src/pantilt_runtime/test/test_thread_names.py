import threading
from pathlib import Path

import pytest
from pantilt_runtime.thread_names import MAX_NAME_BYTES, name_this_thread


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
