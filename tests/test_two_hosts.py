"""Graph test: the live loop split over two network namespaces (ros2_ws/launch/two_hosts.py, issue 15).

One run of the script, the probe's line a second on its output: the loop works across the link (the
controller's acks of images at the frame rate, torque applied, the controller running), survives 20 %
loss into the controller's namespace (still acting, the loss reported on /diagnostics), and, with the
link cut, the hardware's watchdog takes the torque off; once the link is healed control comes back.
Then the script is stopped with SIGINT: every node gone, both namespaces removed. Also the delaying link
alone (TAP devices and the relay): a UDP echo's round trip, total loss and a cut, and the relay's random
loss. Needs root and network namespaces (the loss: iptables, or the relay where iptables is missing):
skipped with the reason where they are missing.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.long]   # namespaces, 30 s: make test-long

pytest.importorskip('rclpy')
from graph_support import LaunchedScript, gone  # noqa: E402

from pantilt_tools.launch import LaunchError, resolve_executable  # noqa: E402
from pantilt_tools.launch.netns import TwoHosts, missing_requirements  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'ros2_ws' / 'launch' / 'two_hosts.py'
NODES = {'hardware', 'tracker', 'controller', 'disturbance'}
#: Seconds after the loop is up: clean, then 20 % loss, then the link cut, then healed.
LOSS_AT, CUT_AT, HEAL_AT = 4.0, 10.0, 14.0
#: Give up this long after the start (discovery across the link takes 5-15 s on a loaded host).
LIMIT_S = 75.0
LINK = re.compile(r'\[launch\] link: (loss|loss off|cut|heal) at')


@pytest.fixture(scope='module', autouse=True)
def can_run():
    missing = missing_requirements()
    if missing:
        pytest.skip('; '.join(missing))
    for package, executable in [('pantilt_hw', 'hardware'), ('pantilt_vision', 'tracker'),
                                ('pantilt_control', 'controller'), ('stewart_disturbance', 'disturbance')]:
        try:
            resolve_executable(package, executable)
        except LaunchError:
            pytest.skip(f'not installed yet: {package}/{executable}')


def _namespaces(pid: int) -> list[str]:
    out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True, check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.startswith(f'pantilt-{pid}-')]


@pytest.fixture
def two_hosts():
    """The script with the loss, the cut and the heal scheduled; its namespaces removed in any case."""
    launched = LaunchedScript(SCRIPT, '--preset', 'yaw-0.5', '--monitor', '--duration', str(LIMIT_S + 30),
                              '--loss', '0.2', '--loss-at', str(LOSS_AT), '--loss-off-at', str(CUT_AT),
                              '--cut-at', str(CUT_AT), '--heal-at', str(HEAL_AT), stop_timeout_s=60.0)
    yield launched
    if launched.proc.poll() is None:
        launched.stop()
    for ns in _namespaces(launched.proc.pid):   # only when the script could not remove them itself
        subprocess.run(['ip', 'netns', 'del', ns], check=False)


def _phases(lines: list[str]) -> dict[str, list[dict]]:
    """The probe's period lines by the link's phase they were printed in."""
    phase = 'clean'
    out: dict[str, list[dict]] = {'clean': [], 'loss': [], 'cut': [], 'heal': []}
    for line in lines:
        if (m := LINK.search(line)) is not None:
            phase = {'loss off': 'cut'}.get(m.group(1), m.group(1))
        elif line.startswith('[probe] {'):
            obj = json.loads(line[len('[probe] '):])
            if 'acks_hz' in obj:
                out[phase].append(obj)
    return out


def _acting(line: dict) -> bool:
    return bool(line['torque']) and any(abs(x) > 0.0 for x in line['torque'])


def _healed(phases: dict[str, list[dict]]) -> bool:
    return any(p['acks_hz'] >= 8.0 and p['hardware']['watchdog_tripped'] == 'False' and _acting(p)
               for p in phases['heal'][1:])


def test_loop_across_two_namespaces_survives_loss_and_a_cut_link(two_hosts):
    deadline = time.monotonic() + LIMIT_S
    while time.monotonic() < deadline and two_hosts.proc.poll() is None:
        if _healed(_phases(list(two_hosts.lines))):
            break
        time.sleep(0.2)
    pids = two_hosts.pids()
    code = two_hosts.stop()
    text = two_hosts.text
    phases = _phases(list(two_hosts.lines))
    assert code == 0, text
    assert set(pids) == NODES, text
    for name, pid in pids.items():
        assert gone(pid), f'{name} (pid {pid}) left behind'
    assert _namespaces(two_hosts.proc.pid) == [], 'the script left its namespaces behind'
    # a veth pair, or the relay where the loss cannot be an iptables rule
    assert re.search(r'link (veth|relay) ', text) and 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in text, text
    # across the link: the controller's acks of images at the frame rate, torque applied, running
    clean = phases['clean']
    assert any(p['acks_hz'] >= 8.0 and _acting(p) and p['controller'].get('state') == 'running'
               for p in clean), json.dumps(clean)
    # 20 % loss into the controller's namespace: still acting, and the loss reported on /diagnostics
    loss = phases['loss']
    assert len(loss) >= 3 and all(p['acks_hz'] >= 4.0 for p in loss[1:]), json.dumps(loss)
    assert any('lost or late' in p['controller'].get('message', '') for p in loss), json.dumps(loss)
    assert any(int(p['controller'].get('missed_frames', '0')) > 0 for p in loss), json.dumps(loss)
    # the link cut: no acks; the hardware's command watchdog has taken the torque off
    cut = phases['cut']
    assert any(p['acks_hz'] == 0.0 and p['hardware']['watchdog_tripped'] == 'True'
               for p in cut), json.dumps(cut)
    # healed: fresh commands, the watchdog released, control acting again
    assert _healed(phases), json.dumps(phases['heal'])
    assert 'the loss (' in text and 'link counters' in text, text


_ECHO = '''
import socket, sys, time
if sys.argv[1] == 'server':
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(('0.0.0.0', 9999))
    s.settimeout(20.0)
    print('up', flush=True)
    try:
        while True:
            data, peer = s.recvfrom(2048)
            s.sendto(data, peer)
    except OSError:
        pass
else:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(0.5)
    for _ in range(int(sys.argv[3])):
        t = time.perf_counter()
        try:
            s.sendto(b'x' * 100, (sys.argv[2], 9999))
            s.recvfrom(2048)
            print(round((time.perf_counter() - t) * 1e3, 3), flush=True)
        except OSError:
            print('lost', flush=True)
'''


def test_relay_link_delays_each_way_drops_and_cuts(tmp_path):
    echo = tmp_path / 'echo.py'
    echo.write_text(_ECHO)
    with TwoHosts(tag=f'{os.getpid() % 10000}t', delay_s=0.02) as hosts:   # names distinct from the script's
        server = subprocess.Popen([*hosts.exec_prefix(hosts.hardware_ns), sys.executable, str(echo),
                                   'server'], stdout=subprocess.PIPE, text=True)
        try:
            assert server.stdout.readline().strip() == 'up'

            def pings(n: int) -> list[str]:
                out = subprocess.run([*hosts.exec_prefix(hosts.controller_ns), sys.executable, str(echo),
                                      'client', hosts.hardware_addr, str(n)],
                                     capture_output=True, text=True, timeout=30).stdout
                return out.split()

            rtts = [float(x) for x in pings(10) if x != 'lost']
            assert len(rtts) >= 9 and min(rtts) >= 40.0, rtts      # 20 ms each way through the relay
            assert sorted(rtts)[len(rtts) // 2] < 60.0, rtts
            hosts.set_loss(1.0)                                      # every packet into the controller's side
            assert pings(3) == ['lost'] * 3
            assert hosts.dropped_packets() >= 3
            hosts.set_loss(0.0)
            hosts.cut()
            assert pings(2) == ['lost'] * 2
            hosts.heal()
            assert 'lost' not in pings(5)[1:]
        finally:
            server.kill()
            server.wait()
        names = (hosts.hardware_ns, hosts.controller_ns)
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True, check=False).stdout
    assert not any(line.split()[0] in names for line in listed.splitlines()), listed
