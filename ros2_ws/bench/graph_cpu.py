#!/usr/bin/env python3
"""Where a running graph's CPU goes, per thread: CPU time and time waiting runnable (not a test).

Run beside a graph (e.g. ``pantilt experiment ros2_ws/scenarios/hil-asc-yaw-0.5.yaml --graph``), from any
shell::

    python ros2_ws/bench/graph_cpu.py [--delay-s 40] [--seconds 20] [--match pantilt]

After ``--delay-s`` it takes every process whose command line holds ``--match`` (default: ``ros2_ws`` or
``pantilt``) and reads each thread's ``/proc/PID/task/TID/schedstat`` twice, ``--seconds`` apart: the
CPU time it ran and the time it waited on a run queue, runnable but not running (what a drive loop loses
to the others on a busy machine), and its time slices. Printed per thread (those above 0.5 % of a core),
in % of one core; the project's own threads carry their names in the kernel (``this_thread``), the
others the process's. ``docs/hardware.md`` (fifth series) has the HIL graph's figures.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

Stats = dict[int, tuple[str, int, int, int]]   # tid → (name, run ns, wait ns, slices)


def graph_processes(patterns: list[str]) -> dict[int, str]:
    """PID → executable name of the Python processes whose command line holds one of ``patterns``."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        line = b' '.join(argv).decode(errors='replace')
        if 'python' in line and any(p in line for p in patterns) and len(argv) > 1:
            out[int(entry.name)] = Path(argv[1].decode(errors='replace')).name
    return out


def thread_stats(pid: int) -> Stats:
    """The threads of ``pid`` now: name, ns run, ns waited runnable, slices (empty once it is gone)."""
    stats: Stats = {}
    try:
        tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return stats
    for tid in tids:
        try:
            name = Path(f'/proc/{pid}/task/{tid}/comm').read_text().strip()
            run, wait, slices = map(int, Path(f'/proc/{pid}/task/{tid}/schedstat').read_text().split())
        except (OSError, ValueError):
            continue
        stats[tid] = (name, run, wait, slices)
    return stats


def main(argv: list[str] | None = None) -> int:
    """Measure and print; 1 when no process matched."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--delay-s', type=float, default=0.0, help='wait this long before measuring, s')
    parser.add_argument('--seconds', type=float, default=20.0, help='the measuring window, s')
    parser.add_argument('--match', action='append', default=None,
                        help='a string of the command lines to take (repeatable; default ros2_ws, pantilt)')
    args = parser.parse_args(argv)
    time.sleep(max(0.0, args.delay_s))
    processes = graph_processes(args.match or ['ros2_ws', 'pantilt'])
    if not processes:
        print('graph_cpu: no matching process', file=sys.stderr)
        return 1
    before = {pid: thread_stats(pid) for pid in processes}
    start = time.monotonic()
    time.sleep(args.seconds)
    after = {pid: thread_stats(pid) for pid in processes}
    span = time.monotonic() - start
    header = ('process', 'thread', 'cpu %', 'waiting %', 'slices/s', 'wait/slice us')
    print('{:16s} {:16s} {:>7s} {:>9s} {:>9s} {:>13s}'.format(*header))
    total_run = total_wait = 0
    for pid, process in processes.items():
        for tid, (name, run1, wait1, n1) in after[pid].items():
            if tid not in before[pid]:
                continue
            _, run0, wait0, n0 = before[pid][tid]
            run, wait, slices = run1 - run0, wait1 - wait0, n1 - n0
            total_run += run
            total_wait += wait
            if run < 0.005e9 * span:
                continue
            print(f'{process[:16]:16s} {name[:16]:16s} {100 * run / 1e9 / span:7.1f} '
                  f'{100 * wait / 1e9 / span:9.1f} {slices / span:9.0f} {wait / max(slices, 1) / 1e3:13.1f}')
    print(f'all threads: {100 * total_run / 1e9 / span:.1f} % of one core running, '
          f'{100 * total_wait / 1e9 / span:.1f} % waiting runnable; {os.cpu_count()} cores, '
          f'load average {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
