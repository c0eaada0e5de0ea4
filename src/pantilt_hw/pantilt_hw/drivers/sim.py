"""The simulator backend: the rig, its camera and the base motion it is shaken with.

The rig is :mod:`pantilt_hw.plant`, the camera :mod:`pantilt_hw.scene`.

The base motion arrives as stamped samples (value, rate, acceleration of the base yaw and pitch, e.g. the
look-ahead points of ``/stewart/base_motion``); :class:`BaseMotionBuffer` interpolates them with quintic
Hermite polynomials, so the base angle, rate and acceleration are continuous and exact for any motion
that is a quintic between samples. Before any sample arrives the base is static at zero.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from pantilt_hw.drivers.base import DriverError, JointSample, PanTiltDriver
from pantilt_hw.plant import PanTiltPlant, RigParameters
from pantilt_hw.scene import CameraParameters, TargetScene
from pantilt_hw.seeding import simulator_seeds

#: The names of /sim/ground_truth, in order.
GROUND_TRUTH_NAMES = ('pan_camera', 'pan_joint', 'pan_base', 'tilt_camera', 'tilt_joint', 'tilt_base')


def yaw_pitch_from_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float]:
    """Yaw and pitch (rad) of an orientation ``Rz(yaw)·Ry(pitch)·Rx(roll)`` (REP-103, pitch +nose down).

    Raises:
        ValueError: the quaternion is not finite or has zero norm.
    """
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError(f'quaternion: finite and non-zero expected, got {(x, y, z, w)!r}')
    x, y, z, w = x / n, y / n, z / n, w / n
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return yaw, pitch


class BaseCoverage(IntEnum):
    """How a base sample was obtained."""

    NONE = 0           # nothing received: static zero base
    BEFORE = 1         # before the first sample: static zero base
    INTERPOLATED = 2
    EXTRAPOLATED = 3   # after the last sample: second-order Taylor for up to ``hold_after_s``, then held


@dataclass(frozen=True)
class BaseSample:
    """Base yaw and pitch [yaw, pitch] at one instant: angle (rad), rate (rad/s), acceleration (rad/s²)."""

    value: np.ndarray
    rate: np.ndarray
    accel: np.ndarray
    coverage: BaseCoverage


def _quintic(t0: float, t1: float, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray,
             v1: np.ndarray, a1: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic Hermite interpolation of value/rate/accel between two samples, and its derivatives."""
    h = t1 - t0
    s = (t - t0) / h
    # p(s) = c0 + c1 s + … + c5 s⁵ with p, p', p'' matching both ends (derivatives in s: ·h, ·h²).
    c0, c1, c2 = p0, v0 * h, 0.5 * a0 * h * h
    d0 = p1 - c0 - c1 - c2
    d1 = v1 * h - c1 - 2.0 * c2
    d2 = a1 * h * h - 2.0 * c2
    c3 = 10.0 * d0 - 4.0 * d1 + 0.5 * d2
    c4 = -15.0 * d0 + 7.0 * d1 - d2
    c5 = 6.0 * d0 - 3.0 * d1 + 0.5 * d2
    value = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    rate = (c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / h
    accel = (2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / (h * h)
    return value, rate, accel


class BaseMotionBuffer:
    """Stamped base samples, interpolated on demand.

    Args:
        hold_after_s: after the last sample, extrapolate for this long (s), then hold the angle.
        keep_s: samples older than this before the latest query are dropped, s.
    """

    def __init__(self, hold_after_s: float = 0.05, keep_s: float = 1.0) -> None:
        """Empty buffer: static zero base."""
        self.hold_after_s = float(hold_after_s)
        self.keep_s = float(keep_s)
        self.received = 0
        self._times: list[int] = []          # ns, sorted
        self._data: dict[int, np.ndarray] = {}   # ns → (3, 2) value/rate/accel of [yaw, pitch]

    @property
    def last_time(self) -> float | None:
        """Time of the latest sample, s (None when empty)."""
        return self._times[-1] * 1e-9 if self._times else None

    def add(self, t: float, value: ArrayLike, rate: ArrayLike, accel: ArrayLike) -> None:
        """Add (or replace) the sample at time ``t`` (s): [yaw, pitch] angle, rate, acceleration.

        Raises:
            ValueError: a non-finite time or value.
        """
        data = np.array([value, rate, accel], dtype=float).reshape(3, 2)
        if not (math.isfinite(t) and np.all(np.isfinite(data))):
            raise ValueError(f'base sample: finite time and values expected, got t={t!r}, {data.tolist()!r}')
        key = round(t * 1e9)
        if key not in self._data:
            bisect.insort(self._times, key)
        self._data[key] = data
        self.received += 1

    def sample(self, t: float) -> BaseSample:
        """Base yaw/pitch angle, rate and acceleration at time ``t`` (s)."""
        zero = np.zeros(2)
        if not self._times:
            return BaseSample(zero, zero, zero, BaseCoverage.NONE)
        self._prune(t)
        key = t * 1e9
        i = bisect.bisect_right(self._times, key)
        if i == 0:
            return BaseSample(zero, zero, zero, BaseCoverage.BEFORE)
        k0 = self._times[i - 1]
        d0 = self._data[k0]
        if i == len(self._times) or k0 == key:
            dt = t - k0 * 1e-9
            if k0 == key or dt <= 0.0:
                return BaseSample(d0[0].copy(), d0[1].copy(), d0[2].copy(), BaseCoverage.INTERPOLATED)
            h = min(dt, self.hold_after_s)
            value = d0[0] + d0[1] * h + 0.5 * d0[2] * h * h
            if dt <= self.hold_after_s:
                return BaseSample(value, d0[1] + d0[2] * h, d0[2].copy(), BaseCoverage.EXTRAPOLATED)
            return BaseSample(value, zero, zero, BaseCoverage.EXTRAPOLATED)
        k1 = self._times[i]
        d1 = self._data[k1]
        value, rate, accel = _quintic(k0 * 1e-9, k1 * 1e-9, d0[0], d0[1], d0[2], d1[0], d1[1], d1[2], t)
        return BaseSample(value, rate, accel, BaseCoverage.INTERPOLATED)

    def _prune(self, t: float) -> None:
        limit = (t - self.keep_s) * 1e9
        n = bisect.bisect_left(self._times, limit)
        if n > 1:
            for key in self._times[:n - 1]:
                del self._data[key]
            del self._times[:n - 1]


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


class SimDriver(PanTiltDriver):
    """The rig simulated: plant of eq. 1 with its unmodelled effects, camera and base motion.

    Time is the plant's: it starts at 0 on ``open`` and moves only by :meth:`advance`.

    Args:
        rig: the rig's constants.
        camera: the camera and target.
        seed: seed of the RVDT noise and the image noise.
    """

    def __init__(self, rig: RigParameters | None = None, camera: CameraParameters | None = None,
                 seed: int | None = None) -> None:
        """Build the models (the device is 'opened' by :meth:`open`)."""
        super().__init__()
        self.rig = rig if rig is not None else RigParameters()
        self.camera = camera if camera is not None else CameraParameters()
        self.seed = seed
        self.base_motion = BaseMotionBuffer()
        self.plant: PanTiltPlant | None = None
        self.scene: TargetScene | None = None

    # -- hooks ----------------------------------------------------------------------------------------
    def _do_open(self) -> None:
        plant_seed, scene_seed = simulator_seeds(self.seed)
        self.plant = PanTiltPlant(self.rig, seed=plant_seed)
        self.scene = TargetScene(self.camera, seed=scene_seed)

    def _do_close(self) -> None:
        self.plant = None
        self.scene = None

    def _do_enable(self) -> None:
        pass

    def _do_disable(self) -> None:
        pass

    def _do_write_torque(self, torque: np.ndarray) -> None:
        self._require_plant().set_torque_command(torque)

    def _do_read_state(self) -> JointSample:
        plant = self._require_plant()
        position, velocity = plant.measure_joints()
        return JointSample(stamp_s=plant.time, position=position, velocity=velocity,
                           effort=plant.applied_torque)

    def _require_plant(self) -> PanTiltPlant:
        if self.plant is None:
            raise DriverError('sim driver is closed')
        return self.plant

    # -- simulation -----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Sim time, s."""
        return self._require_plant().time

    def advance(self, dt: float) -> None:
        """Integrate the rig over ``dt`` s with the torque command held (exact ZOH)."""
        self._require_plant().advance(dt)

    def base_angle(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, BaseCoverage]:
        """Effective base angle θ and rate θ' [pan, tilt] (rad, rad/s) at ``t`` (default: now)."""
        sample = self.base_motion.sample(self.time if t is None else t)
        theta = PanTiltPlant.effective_base_angle(sample.value[0], sample.value[1], self.rig)
        theta_rate = PanTiltPlant.effective_base_angle(sample.rate[0], sample.rate[1], self.rig)
        return theta, theta_rate, sample.coverage

    def ground_truth(self) -> GroundTruth:
        """The truth now."""
        plant = self._require_plant()
        theta, theta_rate, _ = self.base_angle()
        q, qd = plant.joint_angle, plant.joint_rate
        return GroundTruth(stamp_s=plant.time, camera=theta + q, camera_rate=theta_rate + qd, joint=q,
                           joint_rate=qd, base=theta, base_rate=theta_rate)

    def capture(self, out: np.ndarray | None = None, target_visible: bool = True,
                target_offset: ArrayLike = (0.0, 0.0)) -> np.ndarray:
        """Expose a frame now: the image for the camera's current absolute angle (mono8)."""
        plant = self._require_plant()
        if self.scene is None:
            raise DriverError('sim driver is closed')
        theta, _, _ = self.base_angle()
        if out is None:
            out = np.empty((self.camera.height, self.camera.width), dtype=np.uint8)
        self.scene.render_into(out, plant.camera_angle(theta), target_visible, target_offset)
        return out
