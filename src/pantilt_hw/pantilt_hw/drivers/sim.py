"""The simulator backend: its parameters, its configuration and its driver over the simulated rig.

The rig itself (plant of eq. 1, camera, base motion, camera timing, stepped from event to event) is
:class:`pantilt_hw.rig.SimulatedRig`; :class:`SimDriver` is that rig behind the driver interface (the power
stage's state machine of :class:`~pantilt_hw.drivers.base.PanTiltDriver`), and the hardware node's
simulation thread (:mod:`pantilt_hw.sim_loop`) steps it. ``PARAMETERS`` is the backend's part of the node's
parameter table (the node's own is :mod:`pantilt_hw.hardware_config`); :meth:`SimConfig.from_parameters`
validates it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.parameter import Parameter

from pantilt_hw.camera_timing import CameraTiming
from pantilt_hw.drivers.base import DriverError, JointSample, PanTiltDriver
from pantilt_hw.plant import PanTiltPlant, RigParameters
from pantilt_hw.rig import SimulatedRig
from pantilt_hw.scene import CameraParameters
from pantilt_hw.torque_dither import TorqueGrid

__all__ = ['PARAMETERS', 'SimConfig', 'SimConfigError', 'SimDriver']

# (name, default or Parameter.Type for "unset", description, (min, max) or None, read_only)
PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None, bool], ...] = (
    ('seed', 0, 'seed of the simulated noises (RVDT, image, jitter)', (0, 2**31 - 1), False),
    ('sim_time', False, 'sim: own the time and publish /clock (else run on the wall clock)', None, False),
    ('lockstep', False, 'sim_time: wait for /control/processed after each image', None, False),
    ('lockstep_joint_states', False, 'lockstep: also wait after each joint-state sample', None, False),
    ('lockstep_base_motion', True, 'lockstep: also wait until the base motion covers each sampled instant '
     '(a wait that times out marks it stalled until the next message)', None, False),
    ('lockstep_timeout_s', 1.0, 'longest wait for a lock-step ack (wall time), s', (0.001, 60.0), False),
    ('clock_period_s', 0.01, 'sim_time: /clock at least this often in sim time, s', (1e-4, 0.1), False),
    ('real_time_factor', 0.0, 'sim_time: pace at this multiple of real time (0 = as fast as possible)',
     (0.0, 1000.0), False),
    ('integration_step_s', 0.001, 'longest integration step (exact ZOH; bounds command/limit latency), s',
     (1e-5, 0.01), False),
    ('frame_id', 'camera_optical_frame', 'frame_id of the images and camera info', None, False),
    # rig (pantilt_hw.plant.RigParameters)
    ('rig.m', [2132.0, 79100.0], '1/inertia [pan, tilt], rad/s² per N·m', None, False),
    ('rig.friction', 0.5, 'viscous friction b on the joint rate, 1/s', (0.0, 100.0), False),
    ('rig.actuator_lag_s', 0.01, 'first-order torque lag time constant, s (0 = none)', (0.0, 1.0), False),
    ('rig.dac_bits', 12, 'D/A converter resolution, bits (0 = ideal)', (0, 32), False),
    ('rig.accel_full_scale', 20.0, 'D/A full scale as camera acceleration, rad/s²', (1e-6, 1e6), False),
    ('rig.coupling_base', 0.15, 'c_d: base cross-coupling', (-0.99, 0.99), False),
    ('rig.coupling_actuator', 0.10, 'c_u: actuator cross-coupling', (-0.99, 0.99), False),
    ('rig.rvdt_noise_rad', 0.0, 'RVDT angle noise std, rad', (0.0, 1.0), False),
    ('rig.rvdt_resolution_rad', 0.0, 'RVDT angle quantum, rad (0 = ideal)', (0.0, 1.0), False),
    ('rig.rate_resolution_rad_s', 0.0, 'joint-rate quantum, rad/s (0 = ideal)', (0.0, 100.0), False),
    ('rig.servo_torque_lsb_nm', Parameter.Type.DOUBLE_ARRAY,
     'servo rig: torque per current code [pan, tilt], N·m (unset = no servo: the D/A)', None, False),
    ('rig.servo_torque_limit_nm', Parameter.Type.DOUBLE_ARRAY,
     'servo rig: torque limit [pan, tilt], N·m (set with rig.servo_torque_lsb_nm)', None, False),
    # camera (pantilt_hw.scene.CameraParameters, pantilt_hw.camera_timing.CameraTiming)
    ('camera.width', 640, 'image width, px', (8, 8192), False),
    ('camera.height', 480, 'image height, px', (8, 8192), False),
    ('camera.focal_px', 800.0, 'focal length λ, px', (1.0, 1e5), False),
    ('camera.principal_point', Parameter.Type.DOUBLE_ARRAY, '[c_x, c_y], px (unset = image centre)', None,
     False),
    ('camera.target_distance_m', 2.0, 'distance to the target screen, m', (0.01, 1000.0), False),
    ('camera.target_radius_m', 0.05, 'radius of the dark disc, m', (1e-4, 100.0), False),
    ('camera.background_level', 235, 'screen gray level', (0, 255), False),
    ('camera.target_level', 20, 'disc gray level', (0, 255), False),
    ('camera.noise_std', 8.0, 'Gaussian pixel noise std, gray levels', (0.0, 100.0), False),
    ('camera.position_jitter_px', 0.05, 'per-frame Gaussian jitter of the target image, px per axis',
     (0.0, 10.0), False),
    ('camera.frame_rate_hz', 10.0, 'exposures per second, Hz', (0.1, 1000.0), False),
    ('camera.delay_frames', 1, 'delivery delay, frame periods', (0, 100), False),
    ('camera.extra_delay_s', 0.0, 'extra delivery delay, s', (0.0, 10.0), False),
    ('camera.jitter_s', 0.0, 'uniform delivery jitter [0, jitter_s], s', (0.0, 10.0), False),
    ('camera.occlusions', Parameter.Type.DOUBLE_ARRAY,
     'occlusion windows as flat pairs [start_s, end_s, ...] (unset = none)', None, False),
    ('camera.target_offset', [0.0, 0.0], 'target direction [yaw, pitch], rad', None, False),
    ('camera.target_motion_amplitude', [0.0, 0.0], 'sinusoidal target motion [yaw, pitch], rad', None,
     False),
    ('camera.target_motion_frequency_hz', 0.0, 'frequency of the target motion, Hz', (0.0, 100.0), False),
)

#: The backend's parameters applied while configured (with the node's own, ``hardware_config``).
LIVE_PARAMETERS = frozenset({'lockstep_timeout_s', 'real_time_factor'})


class SimConfigError(ValueError):
    """Parameter values the simulator cannot run with (message: "<parameter>: reason")."""


def _pairs(flat: list[float] | None, name: str) -> tuple[tuple[float, float], ...]:
    if not flat:
        return ()
    if len(flat) % 2:
        raise SimConfigError(f'{name}: flat pairs [start_s, end_s, ...] expected, got {len(flat)} values')
    return tuple((float(flat[i]), float(flat[i + 1])) for i in range(0, len(flat), 2))


def _optional_pair(value: Any) -> tuple[float, ...] | None:
    """An array parameter that may be unset (None or empty: a ROS parameter cannot hold None)."""
    return tuple(float(x) for x in value) if value is not None and len(value) else None


@dataclass(frozen=True)
class SimConfig:
    """The simulator backend's settings, validated (built by :meth:`from_parameters`)."""

    seed: int
    sim_time: bool
    lockstep: bool
    lockstep_joint_states: bool
    lockstep_base_motion: bool
    lockstep_timeout_s: float
    clock_period_s: float
    real_time_factor: float
    integration_step_s: float
    joint_state_rate_hz: float
    frame_id: str
    rig: RigParameters
    camera: CameraParameters
    timing: CameraTiming

    @property
    def default_torque_limit(self) -> tuple[float, float]:
        """The torque limit when ``safety.torque_limit`` is unset: the D/A full scale [pan, tilt], N·m."""
        return tuple(float(v) for v in self.rig.torque_full_scale)  # type: ignore[return-value]

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> SimConfig:
        """Validate parameter values (name → value; None = unset), the node's ``joint_state_rate_hz`` too.

        Raises:
            SimConfigError: an inconsistent or invalid value, with the parameter's name.
        """
        v = values
        if v['lockstep'] and not v['sim_time']:
            raise SimConfigError('lockstep: needs sim_time true (lock-step is a simulation-time mode)')
        try:
            rig = RigParameters(
                m=tuple(v['rig.m']), friction=v['rig.friction'], actuator_lag_s=v['rig.actuator_lag_s'],
                dac_bits=v['rig.dac_bits'], accel_full_scale=v['rig.accel_full_scale'],
                coupling_base=v['rig.coupling_base'], coupling_actuator=v['rig.coupling_actuator'],
                rvdt_noise_rad=v['rig.rvdt_noise_rad'], rvdt_resolution_rad=v['rig.rvdt_resolution_rad'],
                rate_resolution_rad_s=v.get('rig.rate_resolution_rad_s', 0.0),
                servo_torque_lsb_nm=_optional_pair(v.get('rig.servo_torque_lsb_nm')),
                servo_torque_limit_nm=_optional_pair(v.get('rig.servo_torque_limit_nm')))
        except ValueError as exc:
            raise SimConfigError(f'rig.{exc}') from None
        try:
            pp = v['camera.principal_point']
            camera = CameraParameters(
                width=v['camera.width'], height=v['camera.height'], focal_px=v['camera.focal_px'],
                principal_point=tuple(pp) if pp else None, target_distance_m=v['camera.target_distance_m'],
                target_radius_m=v['camera.target_radius_m'], background_level=v['camera.background_level'],
                target_level=v['camera.target_level'], noise_std=v['camera.noise_std'],
                position_jitter_px=v['camera.position_jitter_px'])
            timing = CameraTiming(
                frame_rate_hz=v['camera.frame_rate_hz'], delay_frames=v['camera.delay_frames'],
                extra_delay_s=v['camera.extra_delay_s'], jitter_s=v['camera.jitter_s'],
                occlusions=_pairs(v['camera.occlusions'], 'occlusions'),
                target_offset=tuple(v['camera.target_offset']),
                target_motion_amplitude=tuple(v['camera.target_motion_amplitude']),
                target_motion_frequency_hz=v['camera.target_motion_frequency_hz'])
        except ValueError as exc:
            raise SimConfigError(f'camera.{exc}') from None
        js_period = 1.0 / v['joint_state_rate_hz']
        if v['integration_step_s'] > js_period:
            raise SimConfigError(f"integration_step_s: must not exceed the joint-state period {js_period} s, "
                                 f"got {v['integration_step_s']}")
        return cls(
            seed=v['seed'], sim_time=v['sim_time'], lockstep=v['lockstep'],
            lockstep_joint_states=v['lockstep_joint_states'], lockstep_base_motion=v['lockstep_base_motion'],
            lockstep_timeout_s=v['lockstep_timeout_s'], clock_period_s=v['clock_period_s'],
            real_time_factor=v['real_time_factor'], integration_step_s=v['integration_step_s'],
            joint_state_rate_hz=v['joint_state_rate_hz'], frame_id=v['frame_id'], rig=rig, camera=camera,
            timing=timing)


class SimDriver(PanTiltDriver):
    """The simulated rig behind the driver interface: torque in, RVDT samples out.

    The rig (:class:`~pantilt_hw.rig.SimulatedRig`) is built on ``open`` (time 0, joints at rest) and
    dropped on ``close``; whoever owns its time steps :attr:`simulation`.

    Args:
        rig: the rig's constants.
        camera: the camera and target.
        seed: seed of the RVDT noise, the image noise and the delivery jitter.
        timing: the camera's timing (default: the paper's 10 Hz, one frame of delay).
        sample_rate_hz: joint-state samples per second, Hz.
        integration_step_s: longest integration step, s.
        clock_period_s: clock events at least this often, s (None: none; the node's ``sim_time``).
    """

    def __init__(self, rig: RigParameters | None = None, camera: CameraParameters | None = None,
                 seed: int | None = None, *, timing: CameraTiming | None = None,
                 sample_rate_hz: float = 100.0, integration_step_s: float = 0.001,
                 clock_period_s: float | None = None) -> None:
        """Closed: nothing built before :meth:`open`."""
        super().__init__()
        self.rig = rig if rig is not None else RigParameters()
        self.camera = camera if camera is not None else CameraParameters()
        self.timing = timing if timing is not None else CameraTiming()
        self.seed = seed
        self.sample_rate_hz = sample_rate_hz
        self.integration_step_s = integration_step_s
        self.clock_period_s = clock_period_s
        self._simulation: SimulatedRig | None = None

    @classmethod
    def from_config(cls, config: SimConfig) -> SimDriver:
        """The driver the hardware node runs for ``config``."""
        return cls(config.rig, config.camera, config.seed, timing=config.timing,
                   sample_rate_hz=config.joint_state_rate_hz, integration_step_s=config.integration_step_s,
                   clock_period_s=config.clock_period_s if config.sim_time else None)

    @property
    def simulation(self) -> SimulatedRig:
        """The simulated rig (while open).

        Raises:
            DriverError: the driver is closed.
        """
        if self._simulation is None:
            raise DriverError('sim driver is closed')
        return self._simulation

    @property
    def plant(self) -> PanTiltPlant:
        """The rig's plant (while open)."""
        return self.simulation.plant

    @property
    def torque_grid(self) -> TorqueGrid | None:
        """The simulated amplifiers' grid: the rig's servo current or D/A codes (None while closed)."""
        return None if self._simulation is None else self._simulation.plant.torque_grid

    # -- hooks ----------------------------------------------------------------------------------------
    def _do_open(self) -> None:
        self._simulation = SimulatedRig(
            self.rig, self.camera, self.timing, seed=self.seed, sample_rate_hz=self.sample_rate_hz,
            integration_step_s=self.integration_step_s, clock_period_s=self.clock_period_s)

    def _do_close(self) -> None:
        self._simulation = None

    def _do_enable(self) -> None:
        pass

    def _do_disable(self) -> None:
        pass

    def _do_write_torque(self, torque: np.ndarray) -> None:
        self.simulation.set_torque(torque)

    def _do_read_state(self) -> JointSample:
        return self.simulation.read_joints()
