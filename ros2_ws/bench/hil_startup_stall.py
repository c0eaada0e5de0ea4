#!/usr/bin/env python3
"""How long the hardware node's drive loop is held up while the HIL graph starts (not a test).

Each round starts the graph of ``ros2_ws/launch/hil.py`` (rig emulator, hardware node on the emulated
bus, tracker, ASC, disturbance) on a fresh domain, configures and activates the hardware node, lets it
drive ``--active-s`` and reads its ``/diagnostics``: ``cycle_late_ms`` (median / p99 / max over the
cycles so far) and the faults. A cycle late by half a second trips the servos' Bus Watchdog (0.5 s in
``config/hil/hardware.yaml``): the CI failure of 2026-12-25 was one. The cause, and why the project's Fast
DDS profile sets ``healthy_check_timeout_ms``, are in ``docs/latency.md`` § 18::

    python ros2_ws/bench/hil_startup_stall.py [--rounds 12] [--profile FILE]

Before each round the Fast DDS files in ``/dev/shm`` that no process has open are removed, so that each
round starts as on a fresh machine. Results: ``ros2_ws/bench/results/hil_startup_stall.txt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]
SHM = Path('/dev/shm')


def files_in_use() -> set[str]:
    """Names of the files under /dev/shm that some process maps or holds open."""
    used: set[str] = set()
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for line in (proc / 'maps').read_text().splitlines():
                if '/dev/shm/' in line:
                    used.add(line.rsplit('/dev/shm/', 1)[1].strip())
            for fd in (proc / 'fd').iterdir():
                target = os.readlink(fd)
                if target.startswith('/dev/shm/'):
                    used.add(target[len('/dev/shm/'):])
        except OSError:
            continue
    return used


def remove_unused_fastdds_files() -> int:
    """Remove the Fast DDS files under /dev/shm that no process uses; how many were removed."""
    used = files_in_use()
    removed = 0
    for entry in SHM.iterdir():
        if 'fastrtps' in entry.name and entry.name not in used:
            entry.unlink(missing_ok=True)
            removed += 1
    return removed


def hil_nodes(link: Path) -> list:
    """The nodes ros2_ws/launch/hil.py starts for the ASC on yaw at 0.5 Hz."""
    spec = importlib.util.spec_from_file_location('hil_launch', WS / 'launch' / 'hil.py')
    hil = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hil)
    parser = argparse.ArgumentParser()
    hil.add_arguments(parser)
    args = parser.parse_args(['--controller', 'asc', '--preset', 'yaw-0.5', '--link', str(link)])
    return [dataclasses.replace(n, required=False) for n in hil.build_nodes(args)]


def one_round(active_s: float) -> dict[str, str]:
    """Start the graph, activate the hardware node, drive ``active_s``; its last /diagnostics values."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from pantilt_tools.launch import Launch, free_domain_id

    domain = free_domain_id()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('hil_startup_stall', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    heard: list[dict[str, str]] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('hardware'):
                heard.append({kv.key: kv.value for kv in status.values} | {'message': status.message})

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)

    def spin_until(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not predicate():
            executor.spin_once(timeout_sec=0.05)
        return predicate()

    def transition(transition_id: int) -> bool:
        client = node.create_client(ChangeState, '/hardware/change_state')
        if not client.wait_for_service(timeout_sec=30.0):
            return False
        request = ChangeState.Request()
        request.transition.id = transition_id
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        return future.done() and future.result().success

    try:
        with tempfile.TemporaryDirectory() as tmp, open(os.devnull, 'w') as quiet:
            link = Path(tmp) / 'ttyDXL'
            with Launch(hil_nodes(link), domain_id=domain, handle_signals=False, stdout=quiet):
                if not spin_until(link.is_symlink, 30.0):
                    return {'error': 'the emulator made no bus'}
                if not (transition(Transition.TRANSITION_CONFIGURE)
                        and transition(Transition.TRANSITION_ACTIVATE)):
                    return {'error': 'configure or activate failed'}
                activated = time.monotonic()
                spin_until(lambda: time.monotonic() - activated > active_s, active_s + 1.0)
                count = len(heard)
                spin_until(lambda: len(heard) > count, 5.0)
                return heard[-1] if heard else {'error': 'no diagnostics'}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=12, help='graph starts (default 12)')
    parser.add_argument('--active-s', type=float, default=6.0, help='how long each round drives, s')
    parser.add_argument('--profile', type=Path, help="a Fast DDS XML profile (default: the environment's)")
    args = parser.parse_args()
    if args.profile is not None:
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(args.profile.resolve())
    print(f"profile: {os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '(Fast DDS defaults)')}")
    worst = []
    for k in range(args.rounds):
        remove_unused_fastdds_files()
        values = one_round(args.active_s)
        if 'error' in values:
            print(f'round {k + 1}: {values["error"]}')
            continue
        late = values.get('cycle_late_ms', 'n/a')
        print(f"round {k + 1}: cycle_late_ms {late}; faults {values.get('faults')}, "
              f"last fault: {values.get('last_fault')}", flush=True)
        try:
            worst.append(float(late.split('/')[-1]))
        except ValueError:
            pass
    if worst:
        print(f'{len(worst)} rounds: latest cycle > 100 ms in {sum(w > 100 for w in worst)}, '
              f'> 300 ms in {sum(w > 300 for w in worst)}; worst {max(worst):.1f} ms, '
              f'median of the rounds\' worst {sorted(worst)[len(worst) // 2]:.1f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
