"""The simulated rig, stepped from event to event: ROS-free, and the owner of its time.

One object holds the whole physical rig the simulator stands for: the plant of eq. 1 (``plant.py``), the
camera and its target (``scene.py``), the base motion it is shaken with (``base_motion.py``) and the camera's
timing and delivery queue (``camera_timing.py``). Time starts at 0 and moves only by :meth:`advance_to`.
Whoever drives it (the hardware node's simulation thread; a rig emulator behind a serial bus) asks what is
due at the current instant and handles it, in this order:

1. ``CLOCK``: a clock tick is due (only with ``clock_period_s``): :meth:`tick_clock`;
2. ``EXPOSURE``: the camera exposes now: :meth:`expose` renders the frame and queues it for delivery;
3. ``DELIVERY``: a queued frame's delivery instant has come: :meth:`deliver` hands it over (in delivery
   order);
4. ``SAMPLE``: a joint-state sample is due (every ``1/sample_rate_hz``): :meth:`sample`;

then sets the torque for the coming step (:meth:`set_torque`) and moves on to :meth:`next_event_time`, which
is at most ``integration_step_s`` away. Between events the plant is integrated exactly (zero-order hold on
the torque command), so the step bounds only the latency of a torque change, not the accuracy.

:class:`Pacer` keeps a driver of the rig at a multiple of the wall clock (or lets it run flat out).
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from pantilt_hw.base_motion import BaseCoverage, BaseMotionBuffer
from pantilt_hw.camera_timing import CameraTiming
from pantilt_hw.drivers.base import JointSample
from pantilt_hw.plant import PanTiltPlant, RigParameters
from pantilt_hw.scene import CameraParameters, TargetScene
from pantilt_hw.seeding import simulator_seeds

__all__ = ['GROUND_TRUTH_NAMES', 'Frame', 'GroundTruth', 'Pacer', 'RigError', 'RigEvent', 'RigSample',
           'SimulatedRig']

#: The names of /sim/ground_truth, in order.
GROUND_TRUTH_NAMES = ('pan_camera', 'pan_joint', 'pan_base', 'tilt_camera', 'tilt_joint', 'tilt_base')

#: Tolerance of "due now" on the event instants, s.
_EPS = 1e-12


class RigError(ValueError):
    """An invalid stepping parameter, or a step the rig cannot take."""


class RigEvent(IntEnum):
    """What is due at the rig's current instant, in the order it is handled."""

    CLOCK = 0
    EXPOSURE = 1
    DELIVERY = 2
    SAMPLE = 3


@dataclass(frozen=True)
class GroundTruth:
    """The simulator's truth per axis [pan, tilt] at ``stamp_s``.

    Attributes:
        stamp_s: sim time, s.
        camera: camera absolute angle x = θ + q, rad; ``camera_rate`` rad/s.
        joint: joint angle q, rad; ``joint_rate`` rad/s.
        base: effective base angle θ, rad; ``base_rate`` rad/s.
    """

    stamp_s: float
    camera: np.ndarray
    camera_rate: np.ndarray
    joint: np.ndarray
    joint_rate: np.ndarray
    base: np.ndarray
    base_rate: np.ndarray

    def positions(self) -> list[float]:
        """Positions in the order of :data:`GROUND_TRUTH_NAMES`."""
        return [float(v) for k in range(2) for v in (self.camera[k], self.joint[k], self.base[k])]

    def velocities(self) -> list[float]:
        """Velocities in the order of :data:`GROUND_TRUTH_NAMES`."""
        rates = (self.camera_rate, self.joint_rate, self.base_rate)
        return [float(r[k]) for k in range(2) for r in rates]


@dataclass(frozen=True)
class Frame:
    """A camera frame handed over at its delivery instant.

    Attributes:
        number: the exposure's number k (from 0).
        exposure_s: the exposure instant t_k, s (the image's stamp).
        delivery_s: the delivery instant, s.
        data: the image, mono8, row-major ``height × width`` bytes.
    """

    number: int
    exposure_s: float
    delivery_s: float
    data: bytes


@dataclass(frozen=True)
class RigSample:
    """One joint-state sample of the rig.

    Attributes:
        joints: what the RVDTs read (stamped on the plant's clock).
        truth: the simulator's truth at the same instant.
        coverage: how the base motion covered that instant.
    """

    joints: JointSample
    truth: GroundTruth
    coverage: BaseCoverage


class SimulatedRig:
    """The rig simulated: plant of eq. 1, camera, base motion and camera timing, stepped event by event.

    Args:
        rig: the rig's constants.
        camera: the camera and target.
        timing: exposure and delivery timing, occlusions, target motion.
        seed: seed of the RVDT noise, the image noise and the delivery jitter (None: fresh entropy).
        sample_rate_hz: joint-state samples per second, Hz.
        integration_step_s: longest step between two torque updates, s (≤ the sample period).
        clock_period_s: a ``CLOCK`` event at least this often, s (None: no clock events).

    Raises:
        RigError: a rate, step or clock period that is not positive, or a step longer than the sample
            period.
    """

    def __init__(self, rig: RigParameters | None = None, camera: CameraParameters | None = None,
                 timing: CameraTiming | None = None, *, seed: int | None = None,
                 sample_rate_hz: float = 100.0, integration_step_s: float = 0.001,
                 clock_period_s: float | None = None) -> None:
        """Build the models; time 0, joints at rest, no base motion, nothing queued."""
        for name, value in (('sample_rate_hz', sample_rate_hz), ('integration_step_s', integration_step_s),
                            ('clock_period_s', 1.0 if clock_period_s is None else clock_period_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise RigError(f'{name}: a positive finite value expected, got {value!r}')
        if integration_step_s > 1.0 / sample_rate_hz:
            raise RigError(f'integration_step_s: must not exceed the sample period {1.0 / sample_rate_hz} s, '
                           f'got {integration_step_s}')
        self.params = rig if rig is not None else RigParameters()
        self.camera = camera if camera is not None else CameraParameters()
        self.timing = timing if timing is not None else CameraTiming()
        plant_seed, scene_seed = simulator_seeds(seed)
        self.plant = PanTiltPlant(self.params, seed=plant_seed)
        self.scene = TargetScene(self.camera, seed=scene_seed)
        self.base_motion = BaseMotionBuffer()
        self.sample_period_s = 1.0 / sample_rate_hz
        self.integration_step_s = float(integration_step_s)
        self.clock_period_s = clock_period_s
        self._delivery_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
        self._buffer = np.empty((self.camera.height, self.camera.width), dtype=np.uint8)
        self._pending: list[tuple[float, int, float, bytes]] = []   # (delivery, number, exposure, data)
        self._t = 0.0
        self._k_sample = self._k_clock = self._k_frame = 0

    # -- time ---------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The current instant, s.

        The event grid's time; the plant's own clock (``plant.time``, the sum of its steps) stamps the joint
        samples.
        """
        return self._t

    def due(self) -> RigEvent | None:
        """The first event due at the current instant (see the module docstring), None when none is left."""
        t = self._t
        if self.clock_period_s is not None and t >= self._k_clock * self.clock_period_s - _EPS:
            return RigEvent.CLOCK
        if t >= self.timing.exposure_time(self._k_frame) - _EPS:
            return RigEvent.EXPOSURE
        if self._pending and self._pending[0][0] <= t + _EPS:
            return RigEvent.DELIVERY
        if t >= self._k_sample * self.sample_period_s - _EPS:
            return RigEvent.SAMPLE
        return None

    def next_event_time(self) -> float:
        """The instant of the next event, at most ``integration_step_s`` after now, s."""
        t_next = min(self._k_sample * self.sample_period_s, self.timing.exposure_time(self._k_frame),
                     self._t + self.integration_step_s)
        if self.clock_period_s is not None:
            t_next = min(t_next, self._k_clock * self.clock_period_s)
        if self._pending:
            t_next = min(t_next, self._pending[0][0])
        return t_next

    def advance_to(self, t: float) -> None:
        """Integrate the rig up to ``t`` (s) with the torque command held (exact ZOH).

        Raises:
            RigError: ``t`` is not after the current instant.
        """
        if not t > self._t:
            raise RigError(f'advance_to: an instant after {self._t!r} s expected, got {t!r}')
        self.plant.advance(t - self._t)
        self._t = t

    # -- events -------------------------------------------------------------------------------------
    def tick_clock(self) -> float:
        """Handle the ``CLOCK`` event: the instant to publish, s."""
        self._k_clock = math.floor(self._t / self.clock_period_s + 1e-9) + 1
        return self._t

    def expose(self) -> None:
        """Handle the ``EXPOSURE`` event: render the frame for the camera's attitude now and queue it."""
        t = self._t
        timing = self.timing
        self.render_into(self._buffer, timing.target_visible(t), timing.target_offset_at(t))
        heapq.heappush(self._pending, (t + timing.delivery_delay(self._delivery_rng), self._k_frame, t,
                                       self._buffer.tobytes()))
        self._k_frame += 1

    def deliver(self) -> Frame:
        """Handle a ``DELIVERY`` event: the due frame (the earliest queued).

        Raises:
            RigError: no frame is queued.
        """
        if not self._pending:
            raise RigError('deliver: no frame queued')
        delivery, number, exposure, data = heapq.heappop(self._pending)
        return Frame(number=number, exposure_s=exposure, delivery_s=delivery, data=data)

    def oldest_frame_to_come(self) -> float:
        """Exposure instant of the oldest frame still to be delivered (queued or not yet exposed), s."""
        return min([p[2] for p in self._pending] + [self.timing.exposure_time(self._k_frame)])

    def sample(self) -> RigSample:
        """Handle the ``SAMPLE`` event: what the RVDTs read now, the truth and the base coverage."""
        joints = self.read_joints()
        truth = self.ground_truth()
        coverage = self.base_angle()[2]
        self._k_sample += 1
        return RigSample(joints=joints, truth=truth, coverage=coverage)

    # -- the rig now --------------------------------------------------------------------------------
    def set_torque(self, torque: ArrayLike) -> None:
        """Command the motor torque [pan, tilt], N·m, held until the next command."""
        self.plant.set_torque_command(torque)

    def read_joints(self) -> JointSample:
        """What the RVDTs read now (noise and resolution of the rig), stamped on the plant's clock."""
        position, velocity = self.plant.measure_joints()
        return JointSample(stamp_s=self.plant.time, position=position, velocity=velocity,
                           effort=self.plant.applied_torque)

    def add_base_sample(self, t: float, value: ArrayLike, rate: ArrayLike, accel: ArrayLike) -> None:
        """Add a base sample at ``t`` (s): [yaw, pitch] angle (rad), rate (rad/s), acceleration (rad/s²).

        Raises:
            ValueError: a non-finite time or value.
        """
        self.base_motion.add(t, value, rate, accel)

    def base_angle(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, BaseCoverage]:
        """Effective base angle θ and rate θ' [pan, tilt] (rad, rad/s) at ``t`` (default: the plant's now)."""
        sample = self.base_motion.sample(self.plant.time if t is None else t)
        theta = PanTiltPlant.effective_base_angle(sample.value[0], sample.value[1], self.params)
        theta_rate = PanTiltPlant.effective_base_angle(sample.rate[0], sample.rate[1], self.params)
        return theta, theta_rate, sample.coverage

    def ground_truth(self) -> GroundTruth:
        """The truth now."""
        plant = self.plant
        theta, theta_rate, _ = self.base_angle()
        q, qd = plant.joint_angle, plant.joint_rate
        return GroundTruth(stamp_s=plant.time, camera=theta + q, camera_rate=theta_rate + qd, joint=q,
                           joint_rate=qd, base=theta, base_rate=theta_rate)

    def render_into(self, out: np.ndarray, target_visible: bool = True,
                    target_offset: ArrayLike = (0.0, 0.0)) -> np.ndarray:
        """Render into ``out`` (mono8, height × width) the image for the camera's absolute angle now."""
        theta, _, _ = self.base_angle()
        self.scene.render_into(out, self.plant.camera_angle(theta), target_visible, target_offset)
        return out

    def capture(self, target_visible: bool = True, target_offset: ArrayLike = (0.0, 0.0)) -> np.ndarray:
        """A new image (mono8) for the camera's absolute angle now, outside the exposure schedule."""
        out = np.empty((self.camera.height, self.camera.width), dtype=np.uint8)
        return self.render_into(out, target_visible, target_offset)


class Pacer:
    """Keeps simulated time at ``rate`` × the wall clock (monotonic), or lets it run flat out.

    Args:
        rate: sim seconds per wall second (≤ 0: as fast as possible); may be changed at any time.
        sleep: waits for a wall duration (s); e.g. a stop event's ``wait``, so that a stop cuts it short.
        clock: the wall clock, s.
    """

    #: Further behind than this (wall s), the pacer re-anchors instead of running in a burst to catch up.
    REANCHOR_S = 0.1

    def __init__(self, rate: float, sleep: Callable[[float], object] = time.sleep,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Anchored now at sim time 0."""
        self.rate = rate
        self.overruns = 0
        self._sleep = sleep
        self._clock = clock
        self._wall0 = clock()
        self._sim0 = 0.0

    def wall_time(self, t: float) -> float | None:
        """The wall-clock instant of sim time ``t`` (s, the pacer's clock), None when running flat out."""
        return None if self.rate <= 0.0 else self._wall0 + (t - self._sim0) / self.rate

    def wait_until(self, t: float) -> None:
        """Wait until the wall clock reaches sim time ``t`` (s); re-anchor (one overrun) when far behind."""
        if self.rate <= 0.0:
            return
        lag = self._wall0 + (t - self._sim0) / self.rate - self._clock()
        if lag > 0.0:
            self._sleep(lag)
        elif lag < -self.REANCHOR_S:          # far behind (lock-step waits, load): re-anchor, do not burst
            self._wall0, self._sim0 = self._clock(), t
            self.overruns += 1
