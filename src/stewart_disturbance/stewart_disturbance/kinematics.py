"""Kinematics of the 6-6 Stewart platform that shakes the pan/tilt base (the paper's ref. [15], Fig. 4).

Geometry: six base joints on a circle of radius r_b in three pairs centred at 0°, 120°, 240° (each pair
±α_b about its centre), six top joints on a circle of radius r_p in three pairs centred at 60°, 180°,
300° (±α_p). Leg i joins base joint b_i to top joint p_i, legs 1–2, 3–4, 5–6 leaving the three base pairs,
so that neighbouring legs cross over to the neighbouring top pair (the classic "6-6 hexapod").

Pose: the displacement (x, y, z, roll, pitch, yaw) of the top platform frame from its home pose (origin
``home_height`` above the base centre, axes parallel to the base's), REP-103, orientation
R = Rz(yaw)·Ry(pitch)·Rx(roll). Pose rates are the time derivatives of those six numbers (Euler-angle
rates). Units: metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

LEG_NAMES: tuple[str, ...] = tuple(f'leg_{i}' for i in range(1, 7))
CHECK_STEP_S = 0.005
"""Sampling step of :func:`check_motion`, s."""


class SampledMotion(Protocol):
    """What :func:`check_motion` needs of a motion (``waveforms.BaseMotion`` is one)."""

    stop: float

    def sample(self, t: Any) -> Any:
        """Motion sample with ``value`` and ``rate`` arrays of shape (6, N) for N times."""


class WorkspaceError(ValueError):
    """A pose or motion beyond the platform's leg stroke or speed limits.

    Attributes:
        leg: index of the offending leg (0-based), or None.
        value: the offending length (m) or rate (m/s).
        limit: the limit it passes.
    """

    def __init__(self, message: str, leg: int | None = None, value: float = math.nan,
                 limit: float = math.nan) -> None:
        super().__init__(message)
        self.leg = leg
        self.value = value
        self.limit = limit


class KinematicsError(RuntimeError):
    """The forward-kinematics solve did not converge."""


@dataclass(frozen=True)
class StewartGeometry:
    """Dimensions and limits of the 6-6 platform (defaults: the project's small rig, docs/stewart.md).

    Attributes:
        base_radius: r_b, radius of the base joint circle, m.
        top_radius: r_p, radius of the top joint circle, m.
        base_half_angle: α_b, half the angular spacing of a base joint pair, rad, in (0, π/3).
        top_half_angle: α_p, half the angular spacing of a top joint pair, rad, in (0, π/3).
        home_height: height of the top joint plane above the base joint plane at home, m.
        leg_min: shortest leg length (fully retracted), m.
        leg_max: longest leg length (fully extended), m.
        leg_speed_max: largest leg speed |dL/dt|, m/s.
    """

    base_radius: float = 0.30
    top_radius: float = 0.20
    base_half_angle: float = math.radians(10.0)
    top_half_angle: float = math.radians(10.0)
    home_height: float = 0.35
    leg_min: float = 0.36
    leg_max: float = 0.44
    leg_speed_max: float = 0.10

    def __post_init__(self) -> None:
        for name in ('base_radius', 'top_radius', 'home_height', 'leg_min', 'leg_max', 'leg_speed_max'):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name}: must be a finite number > 0, got {v!r}')
        for name in ('base_half_angle', 'top_half_angle'):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 < v < math.pi / 3.0):
                raise ValueError(f'{name}: must be in (0, 60°) rad, got {v!r}')
        if not self.leg_min < self.leg_max:
            raise ValueError(f'leg_min ({self.leg_min} m) must be below leg_max ({self.leg_max} m)')
        home = _leg_lengths_at(self, np.zeros(6))
        if not (self.leg_min < home.min() and home.max() < self.leg_max):
            raise ValueError(f'the home leg length {home[0]:.4f} m is not inside the stroke '
                             f'[{self.leg_min}, {self.leg_max}] m')

    def base_joints(self) -> np.ndarray:
        """Base joint positions b_i in the base frame, m, shape (6, 3)."""
        c = np.radians([0.0, 0.0, 120.0, 120.0, 240.0, 240.0])
        ang = c + np.array([-1, 1, -1, 1, -1, 1]) * self.base_half_angle
        return np.stack([self.base_radius * np.cos(ang), self.base_radius * np.sin(ang), np.zeros(6)], axis=1)

    def top_joints(self) -> np.ndarray:
        """Top joint positions p_i in the top platform frame, m, shape (6, 3)."""
        c = np.radians([-60.0, 60.0, 60.0, 180.0, 180.0, 300.0])
        ang = c + np.array([1, -1, 1, -1, 1, -1]) * self.top_half_angle
        return np.stack([self.top_radius * np.cos(ang), self.top_radius * np.sin(ang), np.zeros(6)], axis=1)


def rotation_matrix(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) (REP-103), angles in rad; shape (3, 3) or (..., 3, 3)."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (roll, pitch, yaw)))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty((*r.shape, 3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def angular_velocity(pose: np.ndarray, pose_rate: np.ndarray) -> np.ndarray:
    """Angular velocity ω (base frame, rad/s) of R = Rz(ψ)Ry(θ)Rx(φ) from Euler-angle rates.

    ω = ψ' ẑ + θ' Rz ŷ + φ' Rz Ry x̂ = (φ' cψ cθ − θ' sψ, φ' sψ cθ + θ' cψ, ψ' − φ' sθ).

    Args:
        pose: poses (N, 6) in AXES order.
        pose_rate: their time derivatives (N, 6).

    Returns:
        ω, shape (N, 3).
    """
    th, psi = pose[:, 4], pose[:, 5]
    dphi, dth, dpsi = pose_rate[:, 3], pose_rate[:, 4], pose_rate[:, 5]
    cth, sth, cpsi, spsi = np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.stack([dphi * cpsi * cth - dth * spsi, dphi * spsi * cth + dth * cpsi, dpsi - dphi * sth],
                    axis=1)


def _rotation_partials(r: np.ndarray, p: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """∂R/∂roll, ∂R/∂pitch, ∂R/∂yaw, each (..., 3, 3)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    z = np.zeros_like(r)
    d_roll = np.stack([
        np.stack([z, cy * sp * cr + sy * sr, -cy * sp * sr + sy * cr], axis=-1),
        np.stack([z, sy * sp * cr - cy * sr, -sy * sp * sr - cy * cr], axis=-1),
        np.stack([z, cp * cr, -cp * sr], axis=-1),
    ], axis=-2)
    d_pitch = np.stack([
        np.stack([-cy * sp, cy * cp * sr, cy * cp * cr], axis=-1),
        np.stack([-sy * sp, sy * cp * sr, sy * cp * cr], axis=-1),
        np.stack([-cp, -sp * sr, -sp * cr], axis=-1),
    ], axis=-2)
    d_yaw = np.stack([
        np.stack([-sy * cp, -sy * sp * sr - cy * cr, -sy * sp * cr + cy * sr], axis=-1),
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1),
        np.stack([z, z, z], axis=-1),
    ], axis=-2)
    return d_roll, d_pitch, d_yaw


def _leg_vectors(geometry: StewartGeometry, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leg vectors l_i = t + R p_i − b_i, shape (N, 6, 3), and R p_i, for poses (N, 6)."""
    R = rotation_matrix(pose[:, 3], pose[:, 4], pose[:, 5])            # (N, 3, 3)
    Rp = np.matmul(R, geometry.top_joints().T).transpose(0, 2, 1)       # (N, 6, 3)
    trans = pose[:, :3].copy()
    trans[:, 2] += geometry.home_height
    return trans[:, None, :] + Rp - geometry.base_joints()[None, :, :], Rp


def _leg_lengths_at(geometry: StewartGeometry, pose: np.ndarray) -> np.ndarray:
    lv, _ = _leg_vectors(geometry, np.atleast_2d(pose))
    return np.linalg.norm(lv, axis=-1)[0]


class StewartPlatform:
    """Inverse and forward kinematics and limit checks of a 6-6 Stewart platform.

    Args:
        geometry: dimensions and limits.
    """

    def __init__(self, geometry: StewartGeometry | None = None) -> None:
        self.geometry = geometry if geometry is not None else StewartGeometry()
        self._b = self.geometry.base_joints()
        self._p = self.geometry.top_joints()
        self.home_leg_length = float(_leg_lengths_at(self.geometry, np.zeros(6))[0])

    @staticmethod
    def _poses(pose: ArrayLike) -> tuple[np.ndarray, bool]:
        """Poses as (N, 6) from (6,) or (6, N), and whether a single pose was given."""
        a = np.asarray(pose, dtype=float)
        if a.shape == (6,):
            return a[None, :], True
        if a.ndim == 2 and a.shape[0] == 6:
            return a.T, False
        raise ValueError(f'pose: expected shape (6,) or (6, N), got {a.shape}')

    def leg_lengths(self, pose: ArrayLike) -> np.ndarray:
        """Inverse kinematics: leg lengths L_i = |t + R p_i − b_i| for a pose.

        Args:
            pose: (x, y, z, roll, pitch, yaw) from home, m and rad; shape (6,) or (6, N).

        Returns:
            Six leg lengths, m, shape (6,) or (6, N).
        """
        P, single = self._poses(pose)
        lv, _ = _leg_vectors(self.geometry, P)
        L = np.linalg.norm(lv, axis=-1)                                   # (N, 6)
        return L[0] if single else L.T

    def jacobian(self, pose: ArrayLike) -> np.ndarray:
        """Analytic Jacobian ∂L_i/∂pose_j (pose in AXES order, angles as Euler angles).

        ∂L_i/∂t = n_i and ∂L_i/∂θ = n_i · (∂R/∂θ) p_i with n_i = l_i / L_i the unit leg vector.

        Args:
            pose: shape (6,) or (6, N).

        Returns:
            Shape (6, 6) (rows: legs) or (N, 6, 6).
        """
        P, single = self._poses(pose)
        lv, _ = _leg_vectors(self.geometry, P)
        n = lv / np.linalg.norm(lv, axis=-1, keepdims=True)               # (N, 6, 3)
        J = np.empty((P.shape[0], 6, 6))
        J[:, :, :3] = n
        for j, dR in enumerate(_rotation_partials(P[:, 3], P[:, 4], P[:, 5])):
            dRp = np.einsum('nij,kj->nki', dR, self._p)                  # (N, 6, 3)
            J[:, :, 3 + j] = np.einsum('nki,nki->nk', n, dRp)
        return J[0] if single else J

    def leg_rates(self, pose: ArrayLike, pose_rate: ArrayLike) -> np.ndarray:
        """Leg speeds dL/dt = J(pose) · d(pose)/dt.

        Args:
            pose: shape (6,) or (6, N), m and rad.
            pose_rate: time derivative of ``pose`` (m/s, Euler-angle rates rad/s), same shape.

        Returns:
            Leg speeds, m/s, shape (6,) or (6, N).
        """
        return self.legs_and_rates(pose, pose_rate)[1]

    def legs_and_rates(self, pose: ArrayLike, pose_rate: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Leg lengths L_i and speeds dL_i/dt = n_i · (dt/dt + ω × R p_i) in one pass.

        Equal to ``leg_lengths(pose)`` and ``jacobian(pose) @ pose_rate`` (ω from the Euler-angle rates
        by :func:`angular_velocity`), at about a third of the cost.

        Args:
            pose: shape (6,) or (6, N), m and rad.
            pose_rate: time derivative of ``pose``, same shape.

        Returns:
            Leg lengths (m) and leg speeds (m/s), each shaped like ``pose``.
        """
        P, single = self._poses(pose)
        Q, _ = self._poses(pose_rate)
        lv, Rp = _leg_vectors(self.geometry, P)
        L = np.sqrt(np.einsum('nki,nki->nk', lv, lv))                     # (N, 6)
        w = angular_velocity(P, Q)[:, None, :]                            # (N, 1, 3)
        vel = Q[:, None, :3] + np.cross(w, Rp)                            # (N, 6, 3)
        rates = np.einsum('nki,nki->nk', lv, vel) / L
        return (L[0], rates[0]) if single else (L.T, rates.T)

    def forward_kinematics(self, leg_lengths: ArrayLike, initial: ArrayLike | None = None,
                           tolerance: float = 1e-12, max_iterations: int = 50) -> np.ndarray:
        """Forward kinematics by Newton's method on L(pose) = leg_lengths with the analytic Jacobian.

        Args:
            leg_lengths: six leg lengths, m.
            initial: starting pose (default home).
            tolerance: stop when max |L(pose) − leg_lengths| < tolerance, m.
            max_iterations: iteration limit.

        Returns:
            The pose (6,), m and rad.

        Raises:
            KinematicsError: no convergence (a pose far from ``initial`` or a singular configuration).
        """
        target = np.asarray(leg_lengths, dtype=float).reshape(6)
        pose = np.zeros(6) if initial is None else np.asarray(initial, dtype=float).reshape(6).copy()
        for _ in range(max_iterations):
            residual = self.leg_lengths(pose) - target
            if np.max(np.abs(residual)) < tolerance:
                return pose
            try:
                pose -= np.linalg.solve(self.jacobian(pose), residual)
            except np.linalg.LinAlgError as exc:
                raise KinematicsError(f'singular Jacobian at pose {pose}') from exc
        raise KinematicsError(f'no convergence in {max_iterations} iterations '
                              f'(residual {np.max(np.abs(residual)):.3g} m)')

    def leg_use(self, leg_lengths: ArrayLike) -> np.ndarray:
        """Fraction of the available stroke used, per leg: 0 at home, 1 at a stroke end.

        (L − L_home)/(L_max − L_home) when extended, (L_home − L)/(L_home − L_min) when retracted.
        """
        L = np.asarray(leg_lengths, dtype=float)
        g, h = self.geometry, self.home_leg_length
        return np.where(L >= h, (L - h) / (g.leg_max - h), (h - L) / (h - g.leg_min))

    def check_pose(self, pose: ArrayLike, pose_rate: ArrayLike | None = None,
                   times: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Refuse a pose (or a sampled trajectory) beyond the leg stroke or speed limits.

        Args:
            pose: shape (6,) or (6, N), m and rad.
            pose_rate: its time derivative (optional; checks the leg speed limit when given).
            times: optional sample times (s) of a trajectory, named in the error message.

        Returns:
            Leg lengths (m) and leg rates (m/s, None without ``pose_rate``), shaped like ``pose``.

        Raises:
            WorkspaceError: the first offending sample, naming the leg and its length or rate vs. limit.
        """
        g = self.geometry
        if pose_rate is None:
            L, rates = self.leg_lengths(pose), None
        else:
            L, rates = self.legs_and_rates(pose, pose_rate)
        checks = [(L, 'length', 'm', lambda x: x > g.leg_max, g.leg_max, 'above the longest'),
                  (L, 'length', 'm', lambda x: x < g.leg_min, g.leg_min, 'below the shortest')]
        if rates is not None:
            checks.append((rates, 'speed', 'm/s', lambda x: np.abs(x) > g.leg_speed_max,
                           g.leg_speed_max, 'above the speed limit'))
        bad_first: tuple | None = None
        for values, what, unit, test, limit, words in checks:
            if not np.all(np.isfinite(values)):
                raise WorkspaceError(f'non-finite leg {what} (pose {np.asarray(pose).tolist()})')
            bad = test(values)
            if np.any(bad):
                cols = np.atleast_2d(bad.T if bad.ndim == 2 else bad[None, :])   # (N, 6)
                k = int(np.argmax(cols.any(axis=1)))
                leg = int(np.argmax(cols[k]))
                if bad_first is None or k < bad_first[0]:
                    v = values[leg] if values.ndim == 1 else values[leg, k]
                    bad_first = (k, leg, float(v), what, unit, limit, words)
        if bad_first is not None:
            k, leg, v, what, unit, limit, words = bad_first
            when = ''
            if times is not None:
                when = f' at t = {float(np.ravel(times)[k]):.3f} s'
            elif np.ndim(L) == 2:
                when = f' at sample {k}'
            raise WorkspaceError(f'{LEG_NAMES[leg]} {what} {abs(v):.4f} {unit} is {words} '
                                 f'{limit:.4f} {unit}{when}', leg=leg, value=v, limit=limit)
        return L, rates


@dataclass(frozen=True)
class MotionCheck:
    """Peak leg use of a motion over the checked horizon.

    Attributes:
        horizon: checked motion-time span, s.
        peak_leg_use: largest fraction of the stroke used (0 home, 1 stroke end).
        peak_leg_speed: largest |dL/dt|, m/s.
    """

    horizon: float
    peak_leg_use: float
    peak_leg_speed: float


def check_motion(motion: SampledMotion, platform: StewartPlatform, horizon: float,
                 step: float = CHECK_STEP_S) -> MotionCheck:
    """Sample ``motion`` over [0, min(stop, horizon)] and refuse it if any sample is beyond the limits.

    Args:
        motion: the motion (a :class:`stewart_disturbance.waveforms.BaseMotion`).
        platform: the platform and its limits.
        horizon: longest motion time checked, s.
        step: sampling step, s.

    Raises:
        WorkspaceError: a sample beyond a leg stroke or speed limit (the message names leg and time).
    """
    end = min(motion.stop, horizon)
    t_all = np.arange(0.0, end + step, step)
    peak_use, peak_speed = 0.0, 0.0
    for k in range(0, t_all.size, 4000):
        t = t_all[k:k + 4000]
        s = motion.sample(t)
        L, rates = platform.check_pose(s.value, s.rate, times=t)
        peak_use = max(peak_use, float(np.max(platform.leg_use(L))))
        peak_speed = max(peak_speed, float(np.max(np.abs(rates))))
    return MotionCheck(float(end), peak_use, peak_speed)
