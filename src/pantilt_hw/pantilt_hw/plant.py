"""The pan/tilt rig of the paper's eq. 1, with the effects the paper leaves out, in one place.

Per axis k (0 = pan = yaw, 1 = tilt = pitch):

- the camera's absolute angle is ``x_k = θ_k + q_k``: θ the effective base angle, q the joint (RVDT) angle;
- the joint obeys ``q_k'' = α_k − b·q_k'`` with the applied angular acceleration
  ``α = M·τ``, ``M = [[m_1, c_u·m_2], [c_u·m_1, m_2]]`` (``m_k = 1/I_k``, eq. 7; c_u the actuator
  cross-coupling through the belts);
- τ is the motor torque after a first-order lag ``τ' = (τ_c − τ)/T_a`` of the commanded torque τ_c, which a
  D/A converter of ``dac_bits`` bits quantises and saturates at ``±accel_full_scale/m_k`` N·m — or, on a
  servo rig (``servo_torque_lsb_nm`` set), the servo's current loop: τ_c is a whole number of Goal Current
  codes times the torque per code (K_t × current LSB), saturating at ``±servo_torque_limit_nm`` (K_t ×
  Current Limit), so that a torque already on that grid passes through unchanged;
- the base enters as ``θ_pan = β_yaw + c_d·β_pitch``, ``θ_tilt = β_pitch + c_d·β_yaw``.

So ``x_k'' = θ_k'' + m_k·τ_k + … − b·q_k'``: eq. 1 with ``d_k(t) = θ_k''(t)``; with the motors off the
camera follows the base. The joint dynamics do not depend on the base, so the state is integrated exactly
(zero-order hold on the commanded torque, matrix exponential) over any step, and the base is needed only
where the camera angle is sampled. The joint readings are quantised to ``rvdt_resolution_rad`` (angle) and
``rate_resolution_rad_s`` (rate) where those are set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from pantilt_hw.torque_dither import TorqueGrid

N_AXES = 2


class PlantError(ValueError):
    """An invalid rig parameter or plant input."""


@dataclass(frozen=True)
class RigParameters:
    """Constants of the rig; the defaults are the reference rig.

    Attributes:
        m: 1/inertia per axis [pan, tilt], rad/s² per N·m (the paper's m_1 = 2.132e3, m_2 = 7.91e4).
        friction: viscous friction b on the joint rate, 1/s.
        actuator_lag_s: time constant T_a of the first-order torque lag, s (0 = none).
        dac_bits: resolution of the D/A converter, bits (0 = ideal, saturation only).
        accel_full_scale: D/A full scale expressed as camera acceleration, rad/s²; the torque full scale
            of axis k is ``accel_full_scale / m_k`` N·m (``math.inf`` = no saturation).
        coupling_base: c_d, the share of the other base angle that each axis sees, 1.
        coupling_actuator: c_u, the share of the other motor's acceleration that each axis sees, 1.
        rvdt_noise_rad: standard deviation of the RVDT angle noise, rad.
        rvdt_resolution_rad: quantum of the RVDT angle reading, rad (0 = ideal; 2π/4096 for a 12-bit
            absolute encoder).
        rate_resolution_rad_s: quantum of the joint-rate reading, rad/s (0 = ideal, the true rate;
            0.229 rev/min for a DYNAMIXEL X-series Present Velocity).
        servo_torque_lsb_nm: torque per servo current code [pan, tilt], N·m (K_t × current LSB), or None
            (no servo: the D/A above). When set, the servo's current quantiser replaces the D/A:
            ``dac_bits`` must be 0 and ``accel_full_scale`` is not used.
        servo_torque_limit_nm: the servo's torque limit [pan, tilt], N·m (K_t × Current Limit); set
            exactly when ``servo_torque_lsb_nm`` is. The largest code is the largest whole number of LSBs
            within it (the Current Limit register holds whole LSBs).
    """

    m: tuple[float, float] = (2132.0, 79100.0)
    friction: float = 0.5
    actuator_lag_s: float = 0.01
    dac_bits: int = 12
    accel_full_scale: float = 20.0
    coupling_base: float = 0.15
    coupling_actuator: float = 0.10
    rvdt_noise_rad: float = 0.0
    rvdt_resolution_rad: float = 0.0
    rate_resolution_rad_s: float = 0.0
    servo_torque_lsb_nm: tuple[float, float] | None = None
    servo_torque_limit_nm: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        """Refuse values that have no physical meaning."""
        m = tuple(float(v) for v in self.m)
        if len(m) != N_AXES or not all(math.isfinite(v) and v > 0.0 for v in m):
            raise PlantError(f'm: two finite positive values (rad/s² per N·m) expected, got {self.m!r}')
        object.__setattr__(self, 'm', m)
        checks = {
            'friction': self.friction >= 0.0 and math.isfinite(self.friction),
            'actuator_lag_s': self.actuator_lag_s >= 0.0 and math.isfinite(self.actuator_lag_s),
            'dac_bits': isinstance(self.dac_bits, int) and 0 <= self.dac_bits <= 32,
            'accel_full_scale': self.accel_full_scale > 0.0,
            'coupling_base': abs(self.coupling_base) < 1.0,
            'coupling_actuator': abs(self.coupling_actuator) < 1.0,
            'rvdt_noise_rad': self.rvdt_noise_rad >= 0.0 and math.isfinite(self.rvdt_noise_rad),
            'rvdt_resolution_rad': (
                self.rvdt_resolution_rad >= 0.0 and math.isfinite(self.rvdt_resolution_rad)
            ),
            'rate_resolution_rad_s': (
                self.rate_resolution_rad_s >= 0.0 and math.isfinite(self.rate_resolution_rad_s)
            ),
        }
        for name, ok in checks.items():
            if not ok:
                raise PlantError(f'{name}: invalid value {getattr(self, name)!r}')
        self._check_servo()

    def _check_servo(self) -> None:
        lsb = _optional_pair(self.servo_torque_lsb_nm, 'servo_torque_lsb_nm', 'torques per code (N·m)')
        limit = _optional_pair(self.servo_torque_limit_nm, 'servo_torque_limit_nm', 'torques (N·m)')
        if (lsb is None) != (limit is None):
            raise PlantError(f'servo_torque_limit_nm: set with servo_torque_lsb_nm (both or neither), got '
                             f'{self.servo_torque_limit_nm!r} with {self.servo_torque_lsb_nm!r}')
        if lsb is not None and limit is not None:
            if any(top < step for top, step in zip(limit, lsb)):
                raise PlantError(f'servo_torque_limit_nm: at least one code (servo_torque_lsb_nm {lsb!r}) '
                                 f'per axis expected, got {limit!r}')
            if self.dac_bits != 0:
                raise PlantError(f"dac_bits: must be 0 with servo_torque_lsb_nm set (the servo's current "
                                 f'quantiser replaces the D/A), got {self.dac_bits!r}')
        object.__setattr__(self, 'servo_torque_lsb_nm', lsb)
        object.__setattr__(self, 'servo_torque_limit_nm', limit)

    @property
    def servo_code_limit(self) -> tuple[int, int] | None:
        """The largest servo current code per axis (symmetric: −limit … +limit), or None without a servo."""
        if self.servo_torque_lsb_nm is None or self.servo_torque_limit_nm is None:
            return None
        codes = (math.floor(top / step * (1.0 + 1e-9))
                 for top, step in zip(self.servo_torque_limit_nm, self.servo_torque_lsb_nm))
        return tuple(codes)  # type: ignore[return-value]

    @property
    def torque_full_scale(self) -> np.ndarray:
        """The actuator's full scale per axis, N·m: the servo's torque limit where set, else the D/A's."""
        if self.servo_torque_limit_nm is not None:
            return np.asarray(self.servo_torque_limit_nm, dtype=float)
        return self.accel_full_scale / np.asarray(self.m)

    @property
    def acceleration_matrix(self) -> np.ndarray:
        """M with α = M·τ, rad/s² per N·m (eq. 7's m_k on the diagonal, c_u·m off it)."""
        m1, m2 = self.m
        cu = self.coupling_actuator
        return np.array([[m1, cu * m2], [cu * m1, m2]])


def _optional_pair(value: object, name: str, what: str) -> tuple[float, float] | None:
    """None, or two finite positive floats (as a tuple), else a PlantError naming the field."""
    if value is None:
        return None
    try:
        pair = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise PlantError(f'{name}: two finite positive {what} or none expected, got {value!r}') from None
    if len(pair) != N_AXES or not all(math.isfinite(v) and v > 0.0 for v in pair):
        raise PlantError(f'{name}: two finite positive {what} or none expected, got {value!r}')
    return pair  # type: ignore[return-value]


@dataclass
class _Discretisation:
    ad: np.ndarray
    bd: np.ndarray


@dataclass
class PanTiltPlant:
    """The rig's joints and motors, integrated exactly between torque commands.

    Args:
        params: the rig's constants.
        seed: seed of the RVDT noise generator.
    """

    params: RigParameters = field(default_factory=RigParameters)
    seed: int | None = None

    def __post_init__(self) -> None:
        """Build the continuous model and the state."""
        p = self.params
        self._lag = p.actuator_lag_s > 0.0
        n = 3 * N_AXES if self._lag else 2 * N_AXES
        a = np.zeros((n, n))
        b = np.zeros((n, N_AXES))
        eye = np.eye(N_AXES)
        a[0:2, 2:4] = eye
        a[2:4, 2:4] = -p.friction * eye
        if self._lag:
            a[2:4, 4:6] = p.acceleration_matrix
            a[4:6, 4:6] = -eye / p.actuator_lag_s
            b[4:6, :] = eye / p.actuator_lag_s
        else:
            b[2:4, :] = p.acceleration_matrix
        self._a, self._b = a, b
        self._cache: dict[float, _Discretisation] = {}
        self._full_scale = tuple(float(v) for v in p.torque_full_scale)
        quantised = p.dac_bits > 0 and all(math.isfinite(v) for v in self._full_scale)
        self._lsb = tuple(2.0 * v / 2**p.dac_bits for v in self._full_scale) if quantised else None
        self._code_min, self._code_max = -(2 ** (p.dac_bits - 1)), 2 ** (p.dac_bits - 1) - 1
        self._servo_lsb = p.servo_torque_lsb_nm
        self._servo_codes = p.servo_code_limit
        self._rng = np.random.default_rng(self.seed)
        self.reset()

    def reset(self) -> None:
        """Joints at rest at zero, torque zero, time zero."""
        self._z = np.zeros(self._a.shape[0])
        self._command = np.zeros(N_AXES)
        self.dac_saturated = np.zeros(N_AXES, dtype=bool)
        self.time = 0.0

    # -- inputs -------------------------------------------------------------------------------------
    @property
    def torque_grid(self) -> TorqueGrid | None:
        """The torques the actuator can output (servo current or D/A codes), None if continuous."""
        if self._servo_lsb is not None and self._servo_codes is not None:
            (pan, tilt), (top_pan, top_tilt) = self._servo_lsb, self._servo_codes
            return TorqueGrid(lsb_nm=(pan, tilt), code_min=(-top_pan, -top_tilt),
                              code_max=(top_pan, top_tilt))
        if self._lsb is None:
            return None
        return TorqueGrid(lsb_nm=(self._lsb[0], self._lsb[1]), code_min=(self._code_min, self._code_min),
                          code_max=(self._code_max, self._code_max))

    def quantise_torque(self, torque: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """What the D/A converter (or the servo's current quantiser) puts out for a torque request.

        Args:
            torque: requested torque [pan, tilt], N·m.

        Returns:
            The output torque (N·m) and, per axis, whether the request saturated (servo: whether its code
            lay beyond the Current Limit).
        """
        request = np.asarray(torque, dtype=float)
        if self._servo_lsb is not None and self._servo_codes is not None:
            lsb = np.asarray(self._servo_lsb)
            top = np.asarray(self._servo_codes, dtype=float)
            codes = np.round(np.clip(request / lsb, -top - 1.0, top + 1.0))
            return np.clip(codes, -top, top) * lsb, np.abs(codes) > top
        full_scale = self.params.torque_full_scale
        bits = self.params.dac_bits
        if bits == 0 or not np.all(np.isfinite(full_scale)):
            out = np.clip(request, -full_scale, full_scale)
        else:
            lsb = 2.0 * full_scale / 2**bits
            codes = np.clip(np.round(request / lsb), -(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
            out = codes * lsb
        saturated = np.abs(request) > full_scale
        return out, saturated

    def set_torque_command(self, torque: ArrayLike) -> None:
        """Command a torque [pan, tilt] (N·m), held until the next command (zero-order hold).

        The same D/A (or servo current) model as :meth:`quantise_torque`, on two scalars (this runs at every
        joint-state sample of a simulation, where numpy's per-call overhead on two elements dominates).

        Raises:
            PlantError: the command is not two finite numbers (the hardware layer drops such commands
                before they get here).
        """
        try:
            if len(torque) != N_AXES:  # type: ignore[arg-type]
                raise TypeError
            request = (float(torque[0]), float(torque[1]))  # type: ignore[index]
        except (TypeError, ValueError):
            raise PlantError(f'torque command: two finite values expected, got {torque!r}') from None
        if not (math.isfinite(request[0]) and math.isfinite(request[1])):
            raise PlantError(f'torque command: two finite values expected, got {torque!r}')
        out = [0.0, 0.0]
        saturated = [False, False]
        if self._servo_lsb is not None and self._servo_codes is not None:
            for k in range(N_AXES):
                lsb, top = self._servo_lsb[k], self._servo_codes[k]
                code = round(min(max(request[k] / lsb, -top - 1.0), top + 1.0))
                saturated[k] = abs(code) > top
                out[k] = min(max(code, -top), top) * lsb
            self._command = np.array(out)
            self.dac_saturated = np.array(saturated)
            return
        for k in range(N_AXES):
            value = request[k]
            full_scale = self._full_scale[k]
            saturated[k] = abs(value) > full_scale
            if self._lsb is None:
                out[k] = min(max(value, -full_scale), full_scale)
            else:
                lsb = self._lsb[k]
                code = min(max(round(value / lsb), self._code_min), self._code_max)
                out[k] = code * lsb
        self._command = np.array(out)
        self.dac_saturated = np.array(saturated)

    # -- integration --------------------------------------------------------------------------------
    def _discretisation(self, dt: float) -> _Discretisation:
        key = round(dt, 12)
        disc = self._cache.get(key)
        if disc is None:
            n, k = self._b.shape
            block = np.zeros((n + k, n + k))
            block[:n, :n] = self._a
            block[:n, n:] = self._b
            phi = expm(block * dt)
            disc = _Discretisation(ad=phi[:n, :n].copy(), bd=phi[:n, n:].copy())
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[key] = disc
        return disc

    def advance(self, dt: float) -> None:
        """Integrate exactly over ``dt`` seconds with the current torque command held.

        Raises:
            PlantError: ``dt`` is not a finite positive duration.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise PlantError(f'advance: positive finite dt expected, got {dt!r}')
        disc = self._cache.get(round(dt, 12)) or self._discretisation(dt)
        self._z = disc.ad.dot(self._z) + disc.bd.dot(self._command)
        self.time += dt

    # -- state --------------------------------------------------------------------------------------
    @property
    def joint_angle(self) -> np.ndarray:
        """True joint angle q [pan, tilt], rad."""
        return self._z[0:2].copy()

    @property
    def joint_rate(self) -> np.ndarray:
        """True joint rate q' [pan, tilt], rad/s."""
        return self._z[2:4].copy()

    @property
    def applied_torque(self) -> np.ndarray:
        """Motor torque after the D/A converter (or servo quantiser) and the lag [pan, tilt], N·m."""
        return self._z[4:6].copy() if self._lag else self._command.copy()

    @property
    def torque_command(self) -> np.ndarray:
        """The D/A converter's (or servo quantiser's) output held now [pan, tilt], N·m."""
        return self._command.copy()

    def measure_joints(self) -> tuple[np.ndarray, np.ndarray]:
        """What the RVDTs read: the joint angle with noise and resolution, and the joint rate.

        Returns:
            Angle [pan, tilt] (rad) and rate [pan, tilt] (rad/s: the true rate, rounded to
            ``rate_resolution_rad_s`` where set — with 0 the sim stands for a driver that differentiates a
            fast RVDT sample stream, with 0.229 rev/min for a servo's Present Velocity).
        """
        angle = self.joint_angle
        p = self.params
        if p.rvdt_noise_rad > 0.0:
            angle = angle + self._rng.normal(0.0, p.rvdt_noise_rad, N_AXES)
        if p.rvdt_resolution_rad > 0.0:
            angle = np.round(angle / p.rvdt_resolution_rad) * p.rvdt_resolution_rad
        rate = self.joint_rate
        if p.rate_resolution_rad_s > 0.0:
            rate = np.round(rate / p.rate_resolution_rad_s) * p.rate_resolution_rad_s
        return angle, rate

    @staticmethod
    def effective_base_angle(base_yaw: ArrayLike, base_pitch: ArrayLike, params: RigParameters) -> np.ndarray:
        """θ = [β_yaw + c_d·β_pitch, β_pitch + c_d·β_yaw] (rad); works on arrays of samples too."""
        yaw = np.asarray(base_yaw, dtype=float)
        pitch = np.asarray(base_pitch, dtype=float)
        cd = params.coupling_base
        return np.stack([yaw + cd * pitch, pitch + cd * yaw])

    def camera_angle(self, base_angle: ArrayLike) -> np.ndarray:
        """Camera absolute angle x = θ + q [pan, tilt], rad, for the effective base angle θ."""
        return np.asarray(base_angle, dtype=float) + self._z[0:2]
