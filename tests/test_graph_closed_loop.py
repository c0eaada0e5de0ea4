"""Graph test: ros2_ws/launch/sim_closed_loop.py runs the loop over DDS (images → angles → commands).

An rclpy subscriber in this process hears the camera images, the tracker's target angles, the
controller's effort commands and the hardware's joint states; then the launch is stopped with
SIGINT and every node process must be gone.
"""

import itertools
import math
import re
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from graph_support import LaunchedScript, gone  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from pantilt_tools.launch import LaunchError, free_domain_id, resolve_executable  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'ros2_ws' / 'launch' / 'sim_closed_loop.py'
NODES = {'hardware', 'tracker', 'controller', 'disturbance'}
EXECUTABLES = [('pantilt_hw', 'hardware'), ('pantilt_vision', 'tracker'), ('pantilt_control', 'controller'),
               ('stewart_disturbance', 'disturbance')]
FRAMES = 25
LOCKSTEP_FRAMES = 50


def _missing() -> list[str]:
    missing = []
    for package, executable in EXECUTABLES:
        try:
            resolve_executable(package, executable)
        except LaunchError:
            missing.append(f'{package}/{executable}')
    return missing


@pytest.fixture(scope='module', autouse=True)
def nodes_installed():
    missing = _missing()
    if missing:
        pytest.skip(f'not installed yet: {", ".join(missing)}')


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.fixture
def domain():
    return free_domain_id()


@pytest.fixture
def listener(domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('graph_test_closed_loop', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    heard: dict[str, list] = {'image': [], 'angles': [], 'command': [], 'joints': [], 'clock': []}
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(Image, '/camera/image_raw', heard['image'].append, qos_profile_sensor_data)
    node.create_subscription(Vector3Stamped, '/vision/target_angles', heard['angles'].append, best_effort)
    node.create_subscription(Float64MultiArray, '/pantilt/effort_command', heard['command'].append,
                             best_effort)
    node.create_subscription(JointState, '/pantilt/joint_states', heard['joints'].append, best_effort)
    node.create_subscription(Clock, '/clock', heard['clock'].append, reliable)
    yield executor, heard
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def spin_until(executor, condition, limit_s: float) -> bool:
    deadline = time.monotonic() + limit_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return condition()


def run_loop(executor, heard, domain, *args, frames: int = FRAMES, wait_for_torque: bool = True,
             processes: set[str] = NODES) -> tuple[LaunchedScript, int]:
    launched = LaunchedScript(SCRIPT, '--domain-id', str(domain), *args, stop_timeout_s=60.0)
    try:
        enough = spin_until(executor, lambda: launched.proc.poll() is not None or (all(
            len(heard[k]) >= frames for k in ('image', 'angles', 'command', 'joints'))
            and (acted(heard) or not wait_for_torque)), 120.0)
        counts = {k: len(v) for k, v in heard.items()}
        assert enough and launched.proc.poll() is None, f'{counts}\n{launched.text}'
        pids = launched.pids()
        assert set(pids) == processes, launched.text
    finally:
        code = launched.stop()
    assert code == 0, launched.text
    for name, pid in pids.items():
        assert gone(pid), f'{name} (pid {pid}) left behind'
    return launched, code


def acted(heard) -> bool:
    return any(any(x != 0.0 for x in c.data) for c in heard['command'])


def check_flow(heard, control: bool = True) -> None:
    image_stamps = {stamp_ns(m) for m in heard['image']}
    angles = heard['angles']
    # every angle answers an image: its stamp is that image's capture stamp
    answered = [m for m in angles if stamp_ns(m) in image_stamps]
    assert len(answered) >= FRAMES // 2
    found = [m for m in angles if math.isfinite(m.vector.x) and math.isfinite(m.vector.y)]
    assert found, 'the tracker never found the target'
    assert all(abs(m.vector.x) < 0.5 and abs(m.vector.y) < 0.5 for m in found)
    for command in heard['command']:
        assert len(command.data) == 2 and all(math.isfinite(x) for x in command.data)
    assert acted(heard) == control, 'the controller never acted' if control else 'control off, torque seen'
    joints = heard['joints'][-1]
    assert list(joints.name) == ['pan', 'tilt']


def test_closed_loop_runs_live(listener, domain):
    executor, heard = listener
    run_loop(executor, heard, domain, '--controller', 'asc', '--preset', 'both-0.6')
    check_flow(heard)


def test_closed_loop_runs_live_with_the_tracker_and_controller_composed(listener, domain):
    executor, heard = listener
    launched, _ = run_loop(executor, heard, domain, '--controller', 'asc', '--preset', 'both-0.6',
                           '--compose', processes={'hardware', 'container', 'disturbance'})
    check_flow(heard)
    # the container handed the tracker's found flag and angles to the controller in the process
    routes = next(line for line in launched.lines if 'intra-process:' in line)
    assert '/vision/target_angles: /tracker -> /controller' in routes, routes
    assert '/vision/target_found: /tracker -> /controller' in routes, routes
    # and counted them at exit: every frame's angles handed over, none through DDS only
    counts = next(line for line in launched.lines if 'intra-process, at exit:' in line)
    angles = re.search(r'/vision/target_angles -> /controller: (\d+) handed over, \d+ copies dropped, '
                       r'(\d+) through DDS only', counts)
    assert angles and int(angles.group(1)) >= FRAMES and angles.group(2) == '0', counts


@pytest.mark.parametrize('controller', ['asc', 'avc'])
def test_closed_loop_runs_lockstep_on_sim_time(listener, domain, controller):
    executor, heard = listener
    # lock-step runs faster than real time; the AVC's FIR weights start at zero: the first torque
    # comes a few frames later (run_loop waits for it)
    run_loop(executor, heard, domain, '--controller', controller, '--preset', 'yaw-0.6', '--lockstep',
             frames=LOCKSTEP_FRAMES)
    check_flow(heard)
    clock = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in heard['clock']]
    assert len(clock) > FRAMES and all(b >= a for a, b in itertools.pairwise(clock))
    # images are stamped with sim time: within the /clock range heard
    assert min(stamp_ns(m) for m in heard['image']) <= clock[-1]


def test_closed_loop_with_control_off_puts_out_zero_torque(listener, domain):
    executor, heard = listener
    run_loop(executor, heard, domain, '--controller', 'off', '--preset', 'yaw-0.6', '--lockstep',
             frames=FRAMES, wait_for_torque=False)
    check_flow(heard, control=False)
