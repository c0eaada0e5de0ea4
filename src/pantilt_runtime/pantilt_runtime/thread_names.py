"""Kernel names for the project's own threads, so that ``top -H``, ``ps -L`` and ``/proc`` tell them apart.

Python 3.11 gives a thread its name in Python only: the kernel knows every thread of a node by the
process's name (``hardware``, ``rig_emulator``), so a drive loop and its executor look alike to ``chrt``,
``htop`` or ``ros2_ws/bench/graph_cpu.py``. ROS-free.
"""

from __future__ import annotations

import contextlib
import ctypes
import threading

__all__ = ['MAX_NAME_BYTES', 'name_this_thread']

#: The kernel keeps 15 bytes of a thread's name (``TASK_COMM_LEN`` 16 with its NUL).
MAX_NAME_BYTES = 15
_PR_SET_NAME = 15   # prctl(2)


def name_this_thread(name: str | None = None) -> str:
    """Give the calling thread's kernel name (``/proc/self/task/TID/comm``): ``name``, else its Python name.

    Cut to ``MAX_NAME_BYTES`` bytes of UTF-8; where the kernel has no ``prctl`` (not Linux) nothing happens.

    Returns:
        The name asked for, as cut.
    """
    raw = (name if name is not None else threading.current_thread().name).encode('utf-8')[:MAX_NAME_BYTES]
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_NAME, ctypes.c_char_p(raw), 0, 0, 0)
    return raw.decode('utf-8', errors='ignore')
