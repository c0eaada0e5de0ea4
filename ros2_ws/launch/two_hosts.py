#!/usr/bin/env python3
"""Launch the live closed loop split over two "hosts": two network namespaces joined by one link.

hardware (sim backend, wall clock) + tracker + disturbance in the rig's namespace, the controller in the
other; they find each other over the link (``--discovery subnet``: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
and multicast; ``static-peers``: LOCALHOST plus ROS_STATIC_PEERS=<the other side's address>). The
controller's side has no shared-memory transport (UDP only), so everything it exchanges crosses the link.
``--loss P`` drops packets entering the controller's namespace at random (iptables statistic match; where
iptables is not installed, the link is the relay below with no delay, which drops those frames at random);
``--delay-ms D`` makes the link two TAP devices bridged by a relay that holds every frame D ms each way
(this kernel has no netem). Needs root. Everything made is removed at exit.

  sudo python ros2_ws/launch/two_hosts.py --preset yaw-0.5 --monitor
  sudo python ros2_ws/launch/two_hosts.py --preset yaw-0.5 --loss 0.05 --measure --json out.json
  sudo python ros2_ws/launch/two_hosts.py --preset yaw-0.5 --delay-ms 5 --measure

``--measure`` runs ``pantilt_tools.experiment.loop_probe`` beside the hardware: control off then on, the true
error's RMS and the attenuation, the angles → command latency across the link; ``--monitor`` prints the
probe's line a second. ``--cut-at S --heal-at S`` take the link down and up again at those seconds.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from pantilt_tools.launch import Launch, LaunchError, Node
from pantilt_tools.launch.cli import apply_overrides, build_parser
from pantilt_tools.launch.graph import (
    CONTROLLERS,
    controller_node,
    disturbance_node,
    hardware_node,
    resolve_preset,
    rig_priority,
    tracker_node,
)
from pantilt_tools.launch.netns import NetnsError, TwoHosts, missing_requirements

DISCOVERY = ('subnet', 'static-peers')
#: SCHED_FIFO priority of the nodes: a busy host's default-scheduler load must not starve the loop (on 2
#: shared cores at load 9 the loop on the default scheduler attenuated 0.35 dB), yet below the project's
#: real-time graphs (50) and the HIL emulator (60) that may run beside it.
DEFAULT_THREAD_PRIORITY = 20
#: The controller's Fast DDS profile: UDPv4 only, so that nothing it exchanges takes shared memory
#: (both namespaces see the same /dev/shm) instead of the link.
UDP_ONLY_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor><transport_id>pantilt_udp</transport_id><type>UDPv4</type></transport_descriptor>
    </transport_descriptors>
    <participant profile_name="pantilt_udp_only" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>pantilt_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


class NamespacedLaunch(Launch):
    """A ``Launch`` whose nodes each run in a network namespace (``ip netns exec NS`` before the command).

    Args:
        nodes: As for ``Launch``.
        namespaces: Node label → network namespace (every node must have one).
        **kwargs: As for ``Launch``.
    """

    def __init__(self, nodes: list[Node], namespaces: dict[str, str], **kwargs: object) -> None:
        missing = [n.label for n in nodes if n.label not in namespaces]
        if missing:
            raise LaunchError(f'no network namespace for {", ".join(missing)}')
        self._namespaces = dict(namespaces)
        super().__init__(nodes, **kwargs)

    def _prepare(self, node: Node, tmp: Path):
        child = super()._prepare(node, tmp)
        child.command = ['ip', 'netns', 'exec', self._namespaces[node.label], *child.command]
        return child


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this script's options."""
    group = parser.add_argument_group('two hosts')
    group.add_argument('--controller', choices=CONTROLLERS, help='controller type (default: controller.yaml)')
    group.add_argument('--controller-preset', action='append', default=[], metavar='NAME')
    group.add_argument('--preset', action='append', default=[], metavar='NAME',
                       help='a disturbance preset (e.g. yaw-0.5) or a path; repeatable')
    for node in ('hardware', 'tracker', 'controller', 'disturbance'):
        group.add_argument(f'--{node}-params', action='append', default=[], type=Path, metavar='FILE')
    group.add_argument('--discovery', choices=DISCOVERY, default='subnet',
                       help='how the sides find each other (default: %(default)s)')
    group.add_argument('--loss', type=float, default=0.0, metavar='P',
                       help='drop this fraction (0..1) of the packets entering the controller\'s namespace')
    group.add_argument('--loss-at', type=float, default=0.0, metavar='S',
                       help='apply --loss S seconds after the loop is up (default 0: from the start)')
    group.add_argument('--loss-off-at', type=float, default=None, metavar='S',
                       help='remove the loss again S seconds after the loop is up')
    group.add_argument('--delay-ms', type=float, default=0.0, metavar='D',
                       help='one-way delay of the link, ms (a TAP relay instead of the veth pair)')
    group.add_argument('--cut-at', type=float, default=None, metavar='S', help='cut the link at S s')
    group.add_argument('--heal-at', type=float, default=None, metavar='S', help='heal it at S s')
    group.add_argument('--thread-priority', type=int, default=DEFAULT_THREAD_PRIORITY, metavar='N',
                       help='SCHED_FIFO priority of the nodes, the disturbance node 10 below (default '
                            f'{DEFAULT_THREAD_PRIORITY}: above every process of the default scheduler, below '
                            'the HIL rig emulator and graphs at 50; 0: the default scheduler)')
    group.add_argument('--duration', type=float, default=0.0, metavar='S',
                       help='stop after S s (0: until Ctrl-C, or the end of --measure)')
    group.add_argument('--monitor', action='store_true', help="print the probe's JSON line each period")
    group.add_argument('--probe-period', type=float, default=1.0, metavar='S',
                       help="the probe's period, s (default 1)")
    group.add_argument('--measure', action='store_true', help='control off, then on: attenuation, latency')
    group.add_argument('--settle-s', type=float, default=5.0, help='--measure: before the off window, s')
    group.add_argument('--off-s', type=float, default=20.0, help='--measure: control-off window, s')
    group.add_argument('--on-settle-s', type=float, default=25.0,
                       help='--measure: after control is on, before the on window, s')
    group.add_argument('--on-s', type=float, default=30.0, help='--measure: control-on window, s')
    group.add_argument('--json', type=Path, default=None, metavar='FILE', help='write the result here')


def build_nodes(args: argparse.Namespace) -> list[Node]:
    """The four nodes, each required; the controller last."""
    priority = args.thread_priority
    extra = [resolve_preset(p, 'disturbance') for p in args.preset] + list(args.disturbance_params)
    return [
        hardware_node(extra_params=args.hardware_params, thread_priority=priority),
        tracker_node(extra_params=args.tracker_params, thread_priority=priority),
        disturbance_node(extra_params=extra, thread_priority=rig_priority(priority)),
        controller_node(controller=args.controller, thread_priority=priority,
                        extra_params=[resolve_preset(p, 'controller') for p in args.controller_preset]
                        + list(args.controller_params)),
    ]


def _with_env(node: Node, env: dict[str, str]) -> Node:
    import dataclasses
    return dataclasses.replace(node, env={**(node.env or {}), **env})


def run(args: argparse.Namespace, hosts: TwoHosts, tmp: Path) -> int:
    """Start the graph across ``hosts``, supervise it, run the probe; the exit code."""
    profile = tmp / 'fastdds_udp_only.xml'
    profile.write_text(UDP_ONLY_PROFILE)
    nodes = build_nodes(args)
    if args.measure:   # shaken from rest with control off, as pantilt experiment does
        nodes = apply_overrides(nodes, [('controller', 'enabled', 'false')])
    nodes = apply_overrides(nodes, args.overrides)
    controller_env = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
    rig_env: dict[str, str] = {}
    discovery_range = 'SUBNET'
    if args.discovery == 'static-peers':
        discovery_range = 'LOCALHOST'
        controller_env['ROS_STATIC_PEERS'] = hosts.hardware_addr
        rig_env['ROS_STATIC_PEERS'] = hosts.controller_addr
    nodes = [_with_env(n, controller_env if n.label == 'controller' else rig_env) for n in nodes]
    namespaces = {n.label: hosts.controller_ns if n.label == 'controller' else hosts.hardware_ns
                  for n in nodes}
    launch = NamespacedLaunch(nodes, namespaces, domain_id=args.domain_id,
                              isolated_domain=args.domain_id is None, discovery_range=discovery_range,
                              sigint_timeout_s=args.sigint_timeout,
                              sigterm_timeout_s=args.sigterm_timeout)
    launch.log(f'ROS_DOMAIN_ID={launch.env.get("ROS_DOMAIN_ID", "")} ROS_AUTOMATIC_DISCOVERY_RANGE='
               f'{discovery_range} link {hosts.kind} {hosts.hardware_ns}({hosts.hardware_addr}) <-> '
               f'{hosts.controller_ns}({hosts.controller_addr}) delay {hosts.delay_s * 1e3:g} ms')
    if args.loss > 0 and args.loss_at <= 0:
        hosts.set_loss(args.loss)
        launch.log(f'loss {args.loss:g} on packets entering {hosts.controller_ns}')
    launch.start()
    probe = None
    result_line: dict | None = None
    code: int | None = None
    try:
        probe_cmd = [*hosts.exec_prefix(hosts.hardware_ns), sys.executable, '-m',
                     'pantilt_tools.experiment.loop_probe', '--domain-id', str(launch.domain_id or 0),
                     '--priority', str(args.thread_priority), '--period-s', str(args.probe_period)]
        if args.measure:
            probe_cmd += ['--measure', '--settle-s', str(args.settle_s), '--off-s', str(args.off_s),
                          '--on-settle-s', str(args.on_settle_s), '--on-s', str(args.on_s)]
        if args.measure or args.monitor or _link_events(args):
            env = dict(launch.env, **rig_env)
            probe = subprocess.Popen(probe_cmd, env=env, stdout=subprocess.PIPE, text=True,
                                     stdin=subprocess.DEVNULL)
        start = time.monotonic()
        events = _link_events(args)
        up_at: float | None = None
        lines: list[str] = []
        reader = None
        if probe is not None:
            reader = threading.Thread(target=lambda: lines.extend(iter(probe.stdout.readline, '')),
                                      daemon=True)
            reader.start()
        shown = 0
        while True:
            code = launch.wait(0.1)
            if code is not None:
                break
            now = time.monotonic()
            while shown < len(lines):
                line = lines[shown]
                shown += 1
                obj = json.loads(line) if line.startswith('{') else {}
                if obj.get('event') == 'up':
                    up_at = now
                if 'result' in obj:
                    result_line = obj['result']
                if args.monitor or 'event' in obj or 'result' in obj or 'error' in obj:
                    print(f'[probe] {line.rstrip()}', flush=True)
            t_up = now - up_at if up_at is not None else None
            while events and t_up is not None and t_up >= events[0][0]:
                _, what = events.pop(0)
                if what == 'cut':
                    hosts.cut()
                elif what == 'heal':
                    hosts.heal()
                elif what == 'loss off':
                    hosts.set_loss(0.0)
                else:
                    hosts.set_loss(args.loss)
                launch.log(f'link: {what} at {t_up:.1f} s after the loop was up'
                           + (f' (loss {hosts.loss:g})' if what.startswith('loss') else ''))
            if probe is not None and probe.poll() is not None and shown >= len(lines) and (
                    reader is None or not reader.is_alive()):
                if args.measure or probe.returncode != 0:
                    break
            if args.duration > 0 and now - start >= args.duration:
                break
    finally:
        if probe is not None and probe.poll() is None:
            probe.send_signal(signal.SIGINT)
            try:
                probe.wait(timeout=10)
            except subprocess.TimeoutExpired:
                probe.kill()
                probe.wait()
        final = launch.shutdown()
        counters = hosts.counters()
        launch.log('link counters: ' + ', '.join(
            f'{side} rx {c.rx_bytes} B / tx {c.tx_bytes} B' for side, c in counters.items())
            + (f'; the loss ({hosts.loss_via}) dropped {hosts.dropped_packets()} '
               f'{"frames" if hosts.loss_via == "relay" else "packets"}' if args.loss > 0 else ''))
    if result_line is not None:
        result_line.update({'loss': args.loss, 'loss_via': hosts.loss_via, 'delay_ms': args.delay_ms,
                            'link': hosts.kind,
                            'discovery': args.discovery,
                            'controller_rx_bytes': counters['controller'].rx_bytes,
                            'controller_tx_bytes': counters['controller'].tx_bytes})
        if args.json is not None:
            args.json.write_text(json.dumps(result_line, indent=2) + '\n')
    if code is not None and code != 0:
        launch.log(f'done: {launch.reason} (exit code {code})')
        return code
    if probe is not None and probe.returncode not in (0, None, -signal.SIGINT):
        launch.log(f'done: the probe failed (exit {probe.returncode})')
        return 1
    if args.measure and result_line is None:
        return 1
    launch.log(f'done (exit code {final})')
    return final


def _link_events(args: argparse.Namespace) -> list[tuple[float, str]]:
    events = []
    if args.loss > 0 and args.loss_at > 0:
        events.append((args.loss_at, 'loss'))
    if args.loss > 0 and args.loss_off_at is not None:
        events.append((args.loss_off_at, 'loss off'))
    if args.cut_at is not None:
        events.append((args.cut_at, 'cut'))
    if args.heal_at is not None:
        events.append((args.heal_at, 'heal'))
    return sorted(events)


def main(argv: list[str] | None = None) -> int:
    """Parse, make the namespaces, run, remove them; the exit code (1: cannot run here, 2: usage)."""
    parser = build_parser(__doc__, add_arguments)
    args = parser.parse_args(argv)
    if not 0.0 <= args.loss <= 1.0:
        parser.error(f'--loss: a fraction in 0..1 expected, got {args.loss}')
    if not args.delay_ms >= 0.0:
        parser.error(f'--delay-ms: >= 0 expected, got {args.delay_ms}')
    if args.heal_at is not None and (args.cut_at is None or args.heal_at <= args.cut_at):
        parser.error('--heal-at needs an earlier --cut-at')
    missing = missing_requirements()   # loss: iptables, or the relay where it is missing
    if missing:
        print(f'{parser.prog}: cannot run here: {"; ".join(missing)}', file=sys.stderr)
        return 1
    try:
        with tempfile.TemporaryDirectory(prefix='pantilt-two-hosts-') as tmp, \
                TwoHosts(delay_s=args.delay_ms * 1e-3, relay_priority=args.thread_priority) as hosts:
            return run(args, hosts, Path(tmp))
    except (NetnsError, LaunchError, ValueError) as exc:
        print(f'{parser.prog}: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
