"""Process tests of the launch library with tiny fake executables (no ROS needed, except the SHM test).

A fake ament prefix holds package ``fakepkg`` with executable ``fake`` (behaviour chosen by its
arguments); every test checks that no process is left behind.
"""

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import pantilt_tools.launch.launcher as launcher_module
from pantilt_tools.launch import Launch, LaunchError, Node, free_domain_id
from pantilt_tools.launch.environment import _domain_ports

FAKE = '''
import argparse, json, os, signal, subprocess, sys, time
p = argparse.ArgumentParser()
p.add_argument('--exit-after', type=float)
p.add_argument('--code', type=int, default=0)
p.add_argument('--ignore-int', action='store_true')
p.add_argument('--ignore-term', action='store_true')
p.add_argument('--grandchild', action='store_true')
p.add_argument('--record')
p.add_argument('--dds', action='store_true')
a, rest = p.parse_known_args()
def bye(*_):
    print('bye', flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, signal.SIG_IGN if a.ignore_int else bye)
if a.ignore_term:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
if a.record:
    with open(a.record, 'a') as f:
        f.write(f'{os.getpid()}\\n')
if a.dds:
    import rclpy
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('fake_dds')
    pub = node.create_publisher(__import__('std_msgs.msg', fromlist=['String']).String, 'chatter', 10)
print(json.dumps({'argv': sys.argv[1:], 'env': {k: os.environ.get(k) for k in
      ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'EXTRA')}}),
      flush=True)
if a.grandchild:
    g = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])
    print(f'grandchild {g.pid}', flush=True)
print('ready', flush=True)
t0 = time.monotonic()
while a.exit_after is None or time.monotonic() - t0 < a.exit_after:
    time.sleep(0.01)
print('exiting', flush=True)
sys.exit(a.code)
'''

PID = re.compile(r'\[launch\] (\w+): started \(pid (\d+)\)')
GRANDCHILD = re.compile(r'grandchild (\d+)')


@pytest.fixture(scope='module')
def fake_prefix(tmp_path_factory):
    root = tmp_path_factory.mktemp('prefix')
    (root / 'share/ament_index/resource_index/packages').mkdir(parents=True)
    (root / 'share/ament_index/resource_index/packages/fakepkg').touch()
    (root / 'lib/fakepkg').mkdir(parents=True)
    exe = root / 'lib/fakepkg/fake'
    exe.write_text(f'#!{sys.executable}\n{FAKE}')
    exe.chmod(0o755)
    return root


@pytest.fixture
def prefix(fake_prefix, monkeypatch):
    inherited = os.environ.get('AMENT_PREFIX_PATH', '')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{fake_prefix}{os.pathsep}{inherited}')
    return fake_prefix


@pytest.fixture
def cleans(monkeypatch):
    """Record calls of the SHM clean-up (the real one is exercised by test_kill9_leaves_no_shm_files)."""
    calls = []
    monkeypatch.setattr(launcher_module, 'clean_shared_memory', lambda: calls.append(1) or True)
    return calls


def gone(pid: int) -> bool:
    """True when the process no longer exists (or is a zombie waiting for a reaper we do not own)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ('Z', 'X')


def wait_until(condition, limit_s: float = 20.0, what: str = 'condition') -> None:
    deadline = time.monotonic() + limit_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}')
        time.sleep(0.02)


def wait_for_text(buffer: io.StringIO, pattern: str, count: int = 1) -> None:
    wait_until(lambda: buffer.getvalue().count(pattern) >= count, what=f'{pattern!r} x{count}')


def fake(name: str, *args: str, **kwargs) -> Node:
    return Node('fakepkg', 'fake', name=name, arguments=list(args), **kwargs)


def run(nodes, **kwargs) -> tuple[Launch, io.StringIO]:
    out = io.StringIO()
    kwargs.setdefault('sigint_timeout_s', 2.0)
    kwargs.setdefault('sigterm_timeout_s', 2.0)
    launch = Launch(nodes, stdout=out, handle_signals=False, **kwargs)
    launch.start()
    return launch, out


def json_line(out: io.StringIO, name: str) -> dict:
    for line in out.getvalue().splitlines():
        if line.startswith(f'[{name}] {{'):
            return json.loads(line[len(name) + 3:])
    raise AssertionError(f'no JSON line from {name} in:\n{out.getvalue()}')


def test_command_line_environment_and_prefixed_output(prefix, tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    a: 1\n')
    nodes = [fake('one', parameters=[params, {'rate_hz': 50.0}], remappings=[('/x', '/y')],
                  ros_arguments=['-p', 'k:=v'], env={'EXTRA': 'yes'}, namespace='ns'),
             fake('two')]
    launch, out = run(nodes, domain_id=77)
    try:
        wait_for_text(out, 'ready', 2)
        one = json_line(out, 'one')
        argv = one['argv']
        assert argv[:7] == ['--ros-args', '-r', '__node:=one', '-r', '__ns:=/ns',
                            '--params-file', str(params)]
        assert argv[7] == '--params-file'
        written = Path(argv[8])
        assert 'rate_hz: 50.0' in written.read_text()
        assert argv[9:] == ['-r', '/x:=/y', '-p', 'k:=v']
        assert one['env'] == {'ROS_DOMAIN_ID': '77', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                              'FASTRTPS_DEFAULT_PROFILES_FILE': launch.env['FASTRTPS_DEFAULT_PROFILES_FILE'],
                              'EXTRA': 'yes'}
        assert json_line(out, 'two')['env']['EXTRA'] is None
        assert set(launch.processes()) == {'one', 'two'}
        assert launch.wait(0) is None
    finally:
        code = launch.shutdown()
    assert code == 0
    assert not written.exists()
    text = out.getvalue()
    assert '[one] bye' in text and '[two] bye' in text
    assert all(p.returncode == 0 for p in launch.processes().values())


@pytest.mark.parametrize(('code', 'expected'), [(3, 3), (0, 0)])
def test_required_node_exit_ends_the_launch(prefix, cleans, code, expected):
    launch, out = run([fake('main', '--exit-after', '0.3', '--code', str(code), required=True),
                       fake('helper')])
    try:
        assert launch.wait(20) == expected
        assert f'required node main exited with code {code}' in launch.reason
    finally:
        assert launch.shutdown() == expected
    helper = launch.processes()['helper']
    assert helper.returncode == 0  # stopped by SIGINT
    assert '[helper] bye' in out.getvalue()
    assert cleans == []


def test_non_required_exits_end_the_launch_when_all_exited(prefix):
    launch, out = run([fake('a', '--exit-after', '0.1', '--code', '5'), fake('b', '--exit-after', '0.2')])
    try:
        assert launch.wait(20) == 0
        assert launch.reason == 'all nodes exited'
    finally:
        launch.shutdown()
    assert '[launch] a: exited with code 5' in out.getvalue()


def test_respawn_restarts_a_dead_node(prefix, tmp_path):
    record = tmp_path / 'pids'
    launch, out = run([fake('flaky', '--exit-after', '0.05', '--code', '1', '--record', str(record),
                            respawn=True, respawn_delay_s=0.05), fake('steady')])
    try:
        wait_until(lambda: record.exists() and len(record.read_text().split()) >= 3, what='3 starts')
        assert launch.wait(0) is None
    finally:
        assert launch.shutdown() == 0
    pids = [int(p) for p in record.read_text().split()]
    assert len(set(pids)) == len(pids)
    assert 'flaky: respawning in 0.05 s' in out.getvalue()
    for pid in pids:
        assert gone(pid)


def test_escalation_sigterm_then_sigkill(prefix, cleans):
    launch, out = run([fake('deaf', '--ignore-int'), fake('deafer', '--ignore-int', '--ignore-term')],
                      sigint_timeout_s=0.3, sigterm_timeout_s=0.3)
    wait_for_text(out, 'ready', 2)
    pids = {n: p.pid for n, p in launch.processes().items()}
    assert launch.shutdown() == 0
    procs = launch.processes()
    assert procs['deaf'].returncode == -signal.SIGTERM
    assert procs['deafer'].returncode == -signal.SIGKILL
    text = out.getvalue()
    assert 'deaf, deafer: still running, sending SIGTERM' in text
    assert 'deafer: still running, sending SIGKILL' in text
    assert cleans == [1]
    assert all(gone(pid) for pid in pids.values())


def test_child_killed_by_sigkill_triggers_shm_clean(prefix, cleans):
    launch, out = run([fake('victim', required=True), fake('other')])
    wait_for_text(out, 'ready', 2)
    os.kill(launch.processes()['victim'].pid, signal.SIGKILL)
    try:
        assert launch.wait(20) == 128 + signal.SIGKILL
        assert launch.reason == 'required node victim killed by SIGKILL'
    finally:
        launch.shutdown()
    assert cleans == [1]
    assert 'cleaned stale Fast DDS shared-memory files' in out.getvalue()


def test_sigkill_of_a_respawning_node_cleans_at_once(prefix, cleans):
    launch, out = run([fake('worker', respawn=True, respawn_delay_s=0.0), fake('other')])
    try:
        wait_for_text(out, 'ready', 2)
        first = launch.processes()['worker'].pid
        os.kill(first, signal.SIGKILL)
        wait_until(lambda: cleans == [1] and out.getvalue().count('[worker] ready') == 2,
                   what='clean + respawn')
        assert launch.processes()['worker'].pid != first
        assert launch.wait(0) is None
    finally:
        assert launch.shutdown() == 0
    assert cleans == [1]


def test_grandchildren_are_stopped_with_their_node(prefix):
    launch, out = run([fake('parent', '--grandchild')], sigint_timeout_s=0.5)
    wait_for_text(out, 'ready')
    grandchild = int(GRANDCHILD.search(out.getvalue()).group(1))
    assert not gone(grandchild)
    launch.shutdown()
    wait_until(lambda: gone(grandchild), what='grandchild gone')


def test_missing_executable_starts_nothing(prefix):
    out = io.StringIO()
    launch = Launch([fake('ok'), Node('fakepkg', 'absent')], stdout=out, handle_signals=False)
    with pytest.raises(LaunchError, match="No executable found: 'absent'"):
        launch.start()
    assert 'started' not in out.getvalue()
    assert launch.processes() == {}


def test_missing_parameters_file(prefix, tmp_path):
    launch = Launch([fake('ok', parameters=[tmp_path / 'nope.yaml'])], handle_signals=False)
    with pytest.raises(LaunchError, match='parameters file not found'):
        launch.start()


def test_output_quiet_and_file(prefix, tmp_path):
    log = tmp_path / 'logs' / 'b.log'
    launch, out = run([fake('a', '--exit-after', '0.1', output='quiet'),
                       fake('b', '--exit-after', '0.1', output=f'file:{log}')])
    try:
        assert launch.wait(20) == 0
    finally:
        launch.shutdown()
    text = out.getvalue()
    assert '[a]' not in text and '[b]' not in text
    assert 'ready\nexiting\n' in log.read_text()


def test_context_manager_and_idempotent_shutdown(prefix):
    with Launch([fake('a')], stdout=io.StringIO(), handle_signals=False, sigint_timeout_s=2.0) as launch:
        pid = launch.processes()['a'].pid
        assert not gone(pid)
        with pytest.raises(LaunchError, match='already started'):
            launch.start()
    assert gone(pid)
    assert launch.shutdown() == 0


LAUNCH_SCRIPT = '''
"""A test launch script over fakepkg."""
import sys
from pantilt_tools.launch import Node, launch_main

def build(args):
    return [Node('fakepkg', 'fake', name='a'),
            Node('fakepkg', 'fake', name='b', arguments=['--ignore-int'] if args.deaf else [])]

def extra(parser):
    parser.add_argument('--deaf', action='store_true')

sys.exit(launch_main(build, extra))
'''


@pytest.fixture
def script(tmp_path, prefix):
    path = tmp_path / 'fake_launch.py'
    path.write_text(LAUNCH_SCRIPT)
    return path


def start_script(script, *args) -> tuple[subprocess.Popen, list[str]]:
    proc = subprocess.Popen([sys.executable, str(script), '--sigint-timeout', '1', '--sigterm-timeout', '1',
                             *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    while sum('ready' in line for line in lines) < 2:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
    return proc, lines


def pids_of(lines) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for line in lines if (m := PID.search(line))}


@pytest.mark.parametrize(('signals', 'deaf'), [
    ([signal.SIGTERM], False), ([signal.SIGINT], False), ([signal.SIGINT], True),
    ([signal.SIGINT, signal.SIGINT], True),
])
def test_launcher_forwards_signals_and_leaves_nothing(script, signals, deaf):
    proc, lines = start_script(script, *(['--deaf'] if deaf else []))
    pids = pids_of(lines)
    assert set(pids) == {'a', 'b'}, ''.join(lines)
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.05)
    rest, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, ''.join(lines) + rest
    assert f'received {signals[0].name}, shutting down' in rest
    if deaf and len(signals) == 1:
        assert 'b: still running, sending SIGTERM' in rest
    if len(signals) == 2:
        assert 'again, escalating' in rest
    for pid in pids.values():
        wait_until(lambda pid=pid: gone(pid), what=f'pid {pid} gone')


def test_launcher_killed_by_sigkill_takes_its_children(script):
    proc, lines = start_script(script)
    pids = pids_of(lines)
    assert set(pids) == {'a', 'b'}, ''.join(lines)
    proc.kill()
    proc.communicate(timeout=30)
    for pid in pids.values():  # parent-death signal (SIGTERM) from the kernel
        wait_until(lambda pid=pid: gone(pid), what=f'pid {pid} gone')


def test_kill9_leaves_no_shm_files(prefix):
    """A real Fast DDS participant killed -9: its port files in /dev/shm are cleaned afterwards."""
    pytest.importorskip('rclpy')
    domain = free_domain_id()
    out = io.StringIO()
    launch = Launch([fake('dds', '--dds', required=True)], domain_id=domain, stdout=out, handle_signals=False)
    launch.start()
    try:
        wait_for_text(out, 'ready')
        port_files = [Path(f'/dev/shm/fastrtps_port{p}') for p in _domain_ports(domain)]
        wait_until(lambda: any(f.exists() for f in port_files), what='a Fast DDS port file')
        mine = [f for f in port_files if f.exists()]
        os.kill(launch.processes()['dds'].pid, signal.SIGKILL)
        assert launch.wait(30) == 137
    finally:
        launch.shutdown()
    assert 'cleaned stale Fast DDS shared-memory files' in out.getvalue(), out.getvalue()
    assert [f for f in mine if f.exists()] == []


def test_signal_handlers_installed_and_restored(prefix):
    before = signal.getsignal(signal.SIGINT)
    launch = Launch([fake('a')], stdout=io.StringIO(), sigint_timeout_s=2.0)
    launch.start()
    try:
        assert signal.getsignal(signal.SIGINT) == launch._on_signal
        os.kill(os.getpid(), signal.SIGINT)
        assert launch.wait(20) == 0
        assert launch.reason == 'shutdown requested'
    finally:
        launch.shutdown()
    assert signal.getsignal(signal.SIGINT) is before

