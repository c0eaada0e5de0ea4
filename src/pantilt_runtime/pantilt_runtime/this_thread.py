"""Kernel settings of the calling thread (Linux ``prctl``): its name, how late its sleeps may wake. ROS-free.

Python 3.11 gives a thread its name in Python only: the kernel knows every thread of a node by the
process's name (``hardware``, ``rig_emulator``), so a drive loop and its executor look alike to ``chrt``,
``top -H``, ``ps -L`` or ``ros2_ws/bench/graph_cpu.py``. :func:`name_this_thread` tells the kernel.

A thread on the default scheduler wakes from a sleep up to its timer slack late (50 µs by default);
:func:`sharpen_this_threads_timers` sets it to 1 ns (real-time threads have none).
"""

from __future__ import annotations

import contextlib
import ctypes
import threading

__all__ = ['MAX_NAME_BYTES', 'name_this_thread', 'sharpen_this_threads_timers']

#: The kernel keeps 15 bytes of a thread's name (``TASK_COMM_LEN`` 16 with its NUL).
MAX_NAME_BYTES = 15
# prctl(2) options
_PR_SET_NAME = 15
_PR_SET_TIMERSLACK = 29


def _prctl(option: int, value: int | ctypes.c_char_p) -> None:
    """``prctl(option, value)`` for the calling thread; nothing where there is none (not Linux)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)


def name_this_thread(name: str | None = None) -> str:
    """Give the calling thread's kernel name (``/proc/self/task/TID/comm``): ``name``, else its Python name.

    Cut to ``MAX_NAME_BYTES`` bytes of UTF-8.

    Returns:
        The name asked for, as cut.
    """
    raw = (name if name is not None else threading.current_thread().name).encode('utf-8')[:MAX_NAME_BYTES]
    _prctl(_PR_SET_NAME, ctypes.c_char_p(raw))
    return raw.decode('utf-8', errors='ignore')


def sharpen_this_threads_timers() -> None:
    """Ask the kernel to wake the calling thread's sleeps on time: timer slack 1 ns."""
    _prctl(_PR_SET_TIMERSLACK, 1)
