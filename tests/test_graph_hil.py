"""Graph test: the closed loop through the emulated Dynamixel rig over DDS, as ros2_ws/launch/hil.py has it.

The rig emulator (two emulated XM430-W350 on a pseudo-terminal), the hardware node on its bus
(``backend:=dynamixel``, ros2_ws/config/hil/hardware.yaml), the tracker, the ASC and the disturbance run as
real processes on the wall clock, started with the launch library and the launch script's node list (the
hardware node not required, so that the emulator outlives its SIGKILL).
An rclpy node in this process checks that the loop is closed through the bus — joint states from the
servos, the controller's commands, the current the emulated servos drive, camera images — and then that
a SIGKILLed hardware node leaves no current on: the servos' Bus Watchdog stops them within its period
(ros2_ws/config/hil/hardware.yaml: 0.5 s), seen on the emulator's /diagnostics.
"""

import os
import signal
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_support import gone  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from pantilt_tools.launch import Launch, LaunchError, free_domain_id, resolve_executable  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'ros2_ws' / 'launch' / 'hil.py'
NODES = {'rig_emulator', 'hardware', 'tracker', 'controller', 'disturbance'}
#: The Bus Watchdog of ros2_ws/config/hil/hardware.yaml, s.
BUS_WATCHDOG_S = 0.5


@pytest.fixture(scope='module', autouse=True)
def emulator_installed():
    try:
        resolve_executable('pantilt_hw', 'rig_emulator')
    except LaunchError:
        pytest.skip('pantilt_hw rig_emulator not installed yet')


class Listener:
    """What this process hears of the graph."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('graph_test_hil', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.joints: list[JointState] = []
        self.commands: list[Float64MultiArray] = []
        self.images = 0
        self.emulator: list[tuple[float, dict[str, str]]] = []
        self.hardware: list[dict[str, str]] = []
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        n = self.node
        n.create_subscription(JointState, '/pantilt/joint_states', self.joints.append, best_effort)
        n.create_subscription(Float64MultiArray, '/pantilt/effort_command', self.commands.append, best_effort)
        n.create_subscription(Image, '/camera/image_raw', self._on_image, qos_profile_sensor_data, raw=True)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)

    def _on_image(self, _data: bytes) -> None:
        self.images += 1

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            values['message'] = status.message
            if status.name.startswith('rig_emulator'):
                self.emulator.append((time.monotonic(), values))
            elif status.name.startswith('hardware'):
                self.hardware.append(values)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def domain():
    return free_domain_id()


@pytest.fixture
def listener(domain):
    heard = Listener(domain)
    yield heard
    heard.close()


def driving(values: dict[str, str]) -> bool:
    """The emulator's status says a servo drives current."""
    return any(float(values.get(f'{axis}_torque_nm', '0')) != 0.0 for axis in ('pan', 'tilt'))


def hil_nodes(link: Path) -> list:
    """The nodes ros2_ws/launch/hil.py starts (its own ``build_nodes``), the hardware node not required."""
    import argparse
    import dataclasses
    import importlib.util

    spec = importlib.util.spec_from_file_location('hil_launch', SCRIPT)
    hil = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hil)
    parser = argparse.ArgumentParser()
    hil.add_arguments(parser)
    args = parser.parse_args(['--controller', 'asc', '--preset', 'yaw-0.5', '--link', str(link)])
    nodes = hil.build_nodes(args)
    return [dataclasses.replace(n, required=False) if n.label == 'hardware' else n for n in nodes]


def change_state(listener: Listener, transition: int) -> bool:
    client = listener.node.create_client(ChangeState, '/hardware/change_state')
    assert client.wait_for_service(timeout_sec=30.0)
    request = ChangeState.Request()
    request.transition.id = transition
    future = client.call_async(request)
    listener.executor.spin_until_future_complete(future, timeout_sec=30.0)
    return future.done() and future.result().success


def test_the_loop_closes_through_the_bus_and_a_killed_hardware_node_leaves_no_current(domain, listener,
                                                                                      tmp_path):
    link = tmp_path / 'ttyDXL'
    launch = Launch(hil_nodes(link), domain_id=domain, handle_signals=False)
    with launch:
        assert listener.spin_until(link.is_symlink, 30.0), 'the emulator made no bus'
        assert change_state(listener, Transition.TRANSITION_CONFIGURE)
        assert change_state(listener, Transition.TRANSITION_ACTIVATE)
        # the servos answer: joint states at the configured 200 Hz, the controller's commands, images
        start = len(listener.joints)
        assert listener.spin_until(lambda: len(listener.joints) - start >= 200 and listener.images >= 10
                                   and len(listener.commands) >= 50, 30.0)
        assert all(list(m.name) == ['pan', 'tilt'] for m in listener.joints[-50:])
        # the emulated servos drive the current the commands ask for (the ASC dithers over the codes)
        assert listener.spin_until(lambda: any(driving(v) for _, v in listener.emulator[-5:]), 20.0), \
            (listener.emulator[-3:], listener.hardware[-1:])
        assert listener.spin_until(lambda: listener.hardware and listener.hardware[-1]['message'] == 'active',
                                   5.0), listener.hardware[-1:]
        assert listener.hardware[-1]['driver_state'] == 'enabled'
        # SIGKILL the hardware node: nothing tells the servos; their Bus Watchdog must stop them
        pid = launch.processes()['hardware'].pid
        os.kill(pid, signal.SIGKILL)
        killed = time.monotonic()
        assert listener.spin_until(lambda: gone(pid), 5.0)

        def tripped(values: dict[str, str]) -> bool:
            return values['pan_watchdog_tripped'] == 'True' and values['tilt_watchdog_tripped'] == 'True'

        assert listener.spin_until(lambda: any(t > killed and tripped(v) and not driving(v)
                                               for t, v in listener.emulator), 5.0), listener.emulator[-2:]
        # the emulator reports once a second: the first report of the trip comes within that plus the
        # watchdog's period (what the emulated servos do is tested on their own in test_dynamixel_driver)
        first = next(t for t, v in listener.emulator if t > killed and tripped(v))
        assert first - killed < 1.0 + BUS_WATCHDOG_S + 0.5
        processes = launch.processes()
    assert NODES <= set(processes)
    assert all(gone(p.pid) for p in processes.values())
    assert not link.exists()              # the emulator removed its link
