"""Adaptive sliding control of the pan/tilt platform (the paper's Section 3.2, eqs. 6-25), ROS-free.

Per axis k, once per vision sample at its capture stamp t (x_d = 0 unless a reference is set):

- sliding surface (eq. 6): s = x̃' + λ·x̃, with x̃' the finite difference of the vision samples at their
  real stamps, optionally through a first-order low-pass of time constant ``derivative_tau_s``;
- disturbance estimate (eq. 12): d̂ = ŵᵀz with the basis z of eq. 11 (:mod:`pantilt_control.basis`);
- control (eqs. 9 and 22 with the boundary layer): u = (1/m̂)[−d̂ + x_d'' − λ·x̃' − η·sat(s/φ) − δ·sgn(s)];
  u is the motor torque (N·m), m = 1/I in rad/s² per N·m;
- update laws, discretised with the measured sampling period Δt (forward Euler):
  ŵ ← ŵ + Δt·(Q⁻¹·z̄·s − σ_w·ŵ) (eqs. 17/24) and m̂ ← m̂ + Δt·(ρ⁻¹·s·u − σ_m·m̂) with the projection of
  eqs. 18/25 at m_lower. z̄ = z is the paper's law; ``regressor='filtered'`` uses z filtered by the
  sampled loop's path P from d̂ to s, vision delay included (see :class:`SlidingPath`): per basis
  frequency a rotation by arg P and a normalisation by |P|. This is the adaptive-feedforward / filtered-x
  insight that keeps the gradient right when that path is no longer the 1/(p + η/φ) of eq. 13.
- while the target is lost (``found`` False or a NaN error) adaptation is frozen and the torque is zero;
  the first sample after re-lock restarts the finite difference. Then the re-lock transient (the loop
  bringing back the angle the joint coasted to) runs with faster sliding gains λ_r, η_r, with ŵ and m̂
  frozen and the frequency estimator not fed, until |x̃| has settled (``relock_*`` parameters); a gap in
  the stamps (stale input) is handled like a loss.

With ``basis='adaptive'`` the harmonics of a fixed fundamental are replaced by cosine/sine pairs placed on
the disturbance frequencies estimated online from the base angle θ̂ = x̃ − q
(:mod:`pantilt_control.frequency`), with phase continuity.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm
from scipy.signal import BadCoefficients, ss2tf, tf2ss

from pantilt_control.basis import FourierBasis, FrequencyAdaptiveBasis
from pantilt_control.frequency import FrequencyEstimator, FrequencyEstimatorParameters

N_AXES = 2
BASIS_KINDS = ('fixed', 'adaptive')
REGRESSORS = ('plain', 'filtered')


class AscError(ValueError):
    """Invalid ASC parameters or inputs."""


def _pair(name: str, value: Any, *, positive: bool = True, allow_zero: bool = False) -> tuple[float, float]:
    try:
        values = tuple(float(v) for v in (value if np.ndim(value) else (value, value)))
    except (TypeError, ValueError) as exc:
        raise AscError(f'{name}: two numbers [pan, tilt] expected, got {value!r}') from exc
    if len(values) != N_AXES or not all(math.isfinite(v) for v in values):
        raise AscError(f'{name}: two finite numbers [pan, tilt] expected, got {value!r}')
    for v in values:
        if positive and not (v > 0.0 or (allow_zero and v == 0.0)):
            raise AscError(f'{name}: must be {"≥" if allow_zero else ">"} 0, got {value!r}')
    return values  # type: ignore[return-value]


@dataclass(frozen=True)
class AscParameters:
    """Parameters of the adaptive sliding controller (both axes; per-axis values are [pan, tilt]).

    Attributes:
        sliding_lambda: λ of eq. 6, the slope of the sliding surface, 1/s (> 0).
        eta: η of eq. 9, the reaching gain, rad/s² (> 0); the loop gain inside the boundary layer is η/φ.
        phi: φ, the boundary-layer width, rad/s (> 0).
        delta: δ of Remark 1 (eqs. 22-23), the robust term −δ·sgn(s), rad/s² (0 = off).
        m_hat0: initial m̂ = 1/Î per axis, rad/s² per N·m (> 0).
        m_lower: the known lower bound m_lower of eq. 18 per axis, rad/s² per N·m (0 < m_lower ≤ m_hat0).
        adapt_weights: run the ŵ law (eq. 17/24); False keeps ŵ at zero (pure sliding control).
        adapt_mass: run the m̂ law (eq. 18/25); False keeps m̂ = m_hat0.
        q_inv: Q⁻¹ of eq. 17 with Q = q·I. With ``regressor='plain'`` it multiplies z·s directly
            (ŵ in rad/s², z dimensionless, s in rad/s → 1/s); with ``'filtered'`` the regressor is
            normalised so that q_inv is the adaptation bandwidth of every basis term, 1/s (> 0).
        rho_inv: ρ⁻¹ of eq. 18 per axis, (rad/s² per N·m)/(rad/s · N·m · s) (> 0).
        sigma_w: σ_w of eq. 24, 1/s (≥ 0, 0 = off).
        sigma_m: σ_m of eq. 25, 1/s (≥ 0, 0 = off).
        derivative_tau_s: time constant of the first-order low-pass on x̃', s (0 = raw finite difference).
        basis: ``'fixed'`` (eq. 11: constant + harmonics of ``fundamental_hz``) or ``'adaptive'``
            (constant + ``tone_slots`` pairs on the frequencies estimated online).
        n_terms: n of eq. 11 for the fixed basis (odd, ≥ 1).
        fundamental_hz: fundamental of the fixed basis, Hz (> 0).
        tone_slots: number of cosine/sine pairs of the adaptive basis (≥ 1).
        regressor: ``'plain'`` (z̄ = z, eq. 17 as written) or ``'filtered'`` (z phase-advanced by the
            sampled loop's path from d̂ to s, normalised per frequency).
        loop_delay_frames: delay from a sample's capture to the torque it produces being applied, in
            sampling periods (≥ 0; the reference rig: 1). Used only by the filtered regressor.
        model_damping: viscous friction b assumed by the path model, 1/s (≥ 0).
        model_actuator_lag_s: actuator time constant assumed by the path model, s (≥ 0).
        torque_limit: |u| clip per axis, N·m (0 = no clip here; the D/A saturates anyway).
        dac_bits: resolution of the motor D/A converter, bits (0 = output u as it is). When set, every
            torque handed out (by :meth:`~AdaptiveSlidingController.update` and at each
            :meth:`~AdaptiveSlidingController.inner_command`) is a D/A code chosen by first-order error
            feedback (sigma-delta): the codes average to u and the quantisation error is pushed to high
            frequency, where the double integrator of eq. 1 filters it out.
        dac_full_scale: D/A full scale per axis, N·m (the reference rig: 20 rad/s² / m_k).
        freq_window_s: length of the data window of the frequency estimator, s.
        freq_update_s: interval between two frequency estimates, s.
        freq_min_span_s: data span before the first frequency estimate, s (≤ freq_window_s).
        freq_drop_after: a basis slot whose tone is missing from this many estimates in a row is
            released (its weights zeroed); until then it keeps adapting on its last frequency.
        freq_min_hz: lowest frequency searched, Hz.
        freq_max_hz: highest frequency searched, Hz.
        freq_min_amplitude_rad: a tone is accepted when its amplitude on some axis reaches this, rad.
        freq_relative_amplitude: … and this share of the strongest tone's amplitude, 1.
        freq_max_gap_s: a hole longer than this in the estimator's samples (a target loss and its re-lock
            transient) restarts its window, s; the basis keeps its frequencies until the window has
            refilled ``freq_min_span_s``.
        constant_q_ratio: the constant basis term adapts at this share of ``q_inv``, 1 (0 < ratio ≤ 1).
            Its law is an integrator on s, whose waterbed lifts the broadband band 0.15–0.8 Hz: on the
            sea state (1° RMS) a full-rate constant costs 0.4 dB against ŵ frozen, 0.3 of it 0.1 dB, but
            0.3 leaves a slow transient after a re-lock (occlusion scenario 40 dB instead of 61 dB) and 0.1
            one after switch-on (paper cases down to 42 dB; both measured with freq_min_persistence 5):
            the default keeps the full rate.
        freq_min_purity_db: tonal test: least share of the power near a tone it must explain, dB (a peak of
            broadband base motion explains a few dB only; :func:`pantilt_control.frequency.tonality`).
        freq_max_incoherence: tonal test: largest relative difference between the tone's amplitudes on
            the two halves of the estimator's window, 1.
        freq_min_persistence: estimates in a row a tone must pass the tonal test before a basis pair is
            placed on it. When no tone passes, the ASC runs on its feedback terms (and the constant).
        relock_lambda: λ of eq. 6 during the re-lock transient (after a target loss), 1/s (> 0).
        relock_eta: η of eq. 9 during the re-lock transient, rad/s² (> 0); the boundary layer φ is kept.
            The default pair (1.5, 1.5) puts the sampled loop's slowest pole at 0.925 per frame at 10
            frames/s with one frame of delay (0.910 / 0.935 at half / double the nominal m), against 0.963
            for the steady-state gains: the transient decays about twice as fast.
        relock_settle_rad: the re-lock transient is over once |x̃| stays, on both axes and for
            ``relock_settle_samples`` samples in a row, within this or within ``relock_settle_ratio`` times
            the RMS of x̃ before the loss (whichever is larger), rad (≥ 0).
        relock_settle_ratio: that multiple of the pre-loss RMS of x̃, 1 (≥ 0). It lets a loss that comes
            before ŵ has converged end its transient at the level the loop had reached, so that learning
            resumes at once.
        relock_level_tau_s: time constant of the running mean square of x̃ behind the pre-loss RMS, s (> 0).
        relock_settle_samples: samples in a row within ``relock_settle_rad`` that end the transient (≥ 1).
        relock_timeout_s: longest re-lock transient, s (≥ 0; 0 = no re-lock phase: the steady-state gains
            and the adaptation resume on the second sample after re-lock). During the transient ŵ and m̂
            are frozen (the transient is the loop's answer to the state the joint coasted to, not the
            disturbance the basis models) and the frequency estimator is not fed (eq. 5's angles then
            differ from the joint angles by up to a few tenths of a degree at 10°-15°, which would show as
            a spurious low-frequency tone).
        gap_frames: two samples whose stamps are more than this many sampling periods apart are a gap (the
            input was stale): no finite difference nor adaptation across it, and a re-lock after it (> 1).
    """

    sliding_lambda: float = 0.5
    eta: float = 1.5
    phi: float = 1.0
    delta: float = 0.0
    m_hat0: tuple[float, float] = (2132.0, 79100.0)
    m_lower: tuple[float, float] = (500.0, 20000.0)
    adapt_weights: bool = True
    adapt_mass: bool = False
    q_inv: float = 0.2
    rho_inv: tuple[float, float] = (4.0e6, 5.5e9)
    sigma_w: float = 0.0
    sigma_m: float = 0.0
    derivative_tau_s: float = 0.0
    basis: str = 'adaptive'
    n_terms: int = 15
    fundamental_hz: float = 0.1
    tone_slots: int = 4
    regressor: str = 'filtered'
    loop_delay_frames: float = 1.0
    model_damping: float = 0.5
    model_actuator_lag_s: float = 0.01
    torque_limit: tuple[float, float] = (0.0, 0.0)
    dac_bits: int = 12
    dac_full_scale: tuple[float, float] = (20.0 / 2132.0, 20.0 / 79100.0)
    freq_window_s: float = 20.0
    freq_update_s: float = 1.0
    freq_min_span_s: float = 6.0
    freq_drop_after: int = 5
    freq_min_hz: float = 0.08
    freq_max_hz: float = 1.2
    freq_min_amplitude_rad: float = 2.0e-4
    freq_relative_amplitude: float = 0.03
    freq_max_gap_s: float = 1.0
    constant_q_ratio: float = 1.0
    freq_min_purity_db: float = 10.0
    freq_max_incoherence: float = 0.4
    freq_min_persistence: int = 10
    relock_lambda: float = 1.5
    relock_eta: float = 1.5
    relock_settle_rad: float = 3.0e-4
    relock_settle_ratio: float = 1.5
    relock_level_tau_s: float = 2.0
    relock_settle_samples: int = 5
    relock_timeout_s: float = 10.0
    gap_frames: float = 3.0

    def __post_init__(self) -> None:
        """Validate every field.

        Raises:
            AscError: a field out of range, naming the field and the reason.
        """
        for name in ('sliding_lambda', 'eta', 'phi', 'q_inv', 'fundamental_hz', 'relock_lambda', 'relock_eta',
                     'relock_level_tau_s'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise AscError(f'{name}: must be finite and > 0, got {value!r}')
        for name in ('delta', 'sigma_w', 'sigma_m', 'derivative_tau_s', 'loop_delay_frames', 'model_damping',
                     'model_actuator_lag_s', 'relock_settle_rad', 'relock_settle_ratio', 'relock_timeout_s'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise AscError(f'{name}: must be finite and >= 0, got {value!r}')
        object.__setattr__(self, 'm_hat0', _pair('m_hat0', self.m_hat0))
        object.__setattr__(self, 'm_lower', _pair('m_lower', self.m_lower))
        object.__setattr__(self, 'rho_inv', _pair('rho_inv', self.rho_inv))
        object.__setattr__(self, 'torque_limit', _pair('torque_limit', self.torque_limit, allow_zero=True))
        object.__setattr__(self, 'dac_full_scale', _pair('dac_full_scale', self.dac_full_scale))
        bits = self.dac_bits
        if isinstance(bits, bool) or not isinstance(bits, int) or not 0 <= bits <= 32:
            raise AscError(f'dac_bits: must be an integer in 0..32, got {self.dac_bits!r}')
        for k in range(N_AXES):
            if self.m_lower[k] > self.m_hat0[k]:
                raise AscError(f'm_lower: must not exceed m_hat0 ({self.m_lower} > {self.m_hat0})')
        if self.basis not in BASIS_KINDS:
            raise AscError(f'basis: one of {BASIS_KINDS} expected, got {self.basis!r}')
        if self.regressor not in REGRESSORS:
            raise AscError(f'regressor: one of {REGRESSORS} expected, got {self.regressor!r}')
        gap = self.gap_frames
        if not (isinstance(gap, int | float) and math.isfinite(gap) and gap > 1.0):
            raise AscError(f'gap_frames: must be finite and > 1, got {self.gap_frames!r}')
        for name in ('n_terms', 'tone_slots', 'freq_drop_after', 'relock_settle_samples',
                     'freq_min_persistence'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise AscError(f'{name}: must be an integer >= 1, got {value!r}')
        ratio = self.constant_q_ratio
        if not (isinstance(ratio, int | float) and math.isfinite(ratio) and 0.0 < ratio <= 1.0):
            raise AscError(f'constant_q_ratio: must be in (0, 1], got {ratio!r}')
        if self.n_terms % 2 == 0:
            raise AscError(f'n_terms: must be odd (a constant plus cosine/sine pairs), got {self.n_terms}')
        for name in ('adapt_weights', 'adapt_mass'):
            if not isinstance(getattr(self, name), bool):
                raise AscError(f'{name}: must be a bool, got {getattr(self, name)!r}')
        try:
            self.frequency_parameters()
        except ValueError as exc:
            raise AscError(str(exc)) from exc

    @property
    def loop_gain(self) -> float:
        """η/φ, the gain on s inside the boundary layer, 1/s."""
        return self.eta / self.phi

    def frequency_parameters(self) -> FrequencyEstimatorParameters:
        """The frequency estimator's parameters taken from the ``freq_*`` fields."""
        return FrequencyEstimatorParameters(
            window_s=self.freq_window_s,
            update_interval_s=self.freq_update_s,
            min_span_s=self.freq_min_span_s,
            min_hz=self.freq_min_hz,
            max_hz=self.freq_max_hz,
            max_tones=self.tone_slots,
            min_amplitude=self.freq_min_amplitude_rad,
            relative_amplitude=self.freq_relative_amplitude,
            max_gap_s=self.freq_max_gap_s,
            min_purity_db=self.freq_min_purity_db,
            max_incoherence=self.freq_max_incoherence,
            min_persistence=self.freq_min_persistence,
        )

    def replace(self, **changes: Any) -> AscParameters:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: dict[str, Any], base: AscParameters | None = None) -> AscParameters:
        """Build from a flat mapping of field names (e.g. ROS parameters) over ``base``.

        Raises:
            AscError: an unknown key or an invalid value.
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise AscError(f'unknown ASC parameter(s): {", ".join(unknown)}')
        return replace(base if base is not None else cls(), **values)


#: The paper's Section 4 values: φ = 0.1, η = 10, λ = 0.1, n = 15 (0.1 Hz fundamental), m as given,
#: eq. 17 as written (plain regressor), m̂ adapted (eq. 18). ρ and Q are not stated in the paper: Q⁻¹ gives
#: the same ideal adaptation time constant as the default (continuous loop: rate ≈ Q⁻¹/(η/φ) = 0.5 /s),
#: ρ⁻¹ the same as the default's.
PAPER = AscParameters(
    relock_timeout_s=0.0,
    sliding_lambda=0.1,
    eta=10.0,
    phi=0.1,
    m_hat0=(2132.0, 79100.0),
    m_lower=(500.0, 20000.0),
    adapt_mass=True,
    q_inv=50.0,
    basis='fixed',
    n_terms=15,
    fundamental_hz=0.1,
    regressor='plain',
    dac_bits=0,
    constant_q_ratio=1.0,
)

#: The shipped defaults: a loop gain well below 1/T_s, the delay-compensated (filtered) regressor and the
#: frequency-adaptive basis.
DEFAULT = AscParameters()

#: The paper's fixed 15-term basis with the shipped loop gains and the filtered regressor.
FIXED_BASIS = AscParameters(basis='fixed', q_inv=0.1)

ASC_PRESETS: dict[str, AscParameters] = {'paper': PAPER, 'default': DEFAULT, 'fixed_basis': FIXED_BASIS}


def preset(name: str, **overrides: Any) -> AscParameters:
    """A preset by name with some fields overridden.

    Raises:
        AscError: unknown preset or invalid override.
    """
    if name not in ASC_PRESETS:
        raise AscError(f'unknown ASC preset {name!r} (known: {", ".join(ASC_PRESETS)})')
    return AscParameters.from_mapping(overrides, ASC_PRESETS[name])


def saturation(value: ArrayLike) -> np.ndarray:
    """sat(x) = clip(x, −1, 1), the boundary-layer function of eq. 9."""
    # minimum(maximum()) is np.clip's arithmetic without its Python wrappers (a few µs per call)
    return np.minimum(np.maximum(np.asarray(value, dtype=float), -1.0), 1.0)


def sliding_surface(error: ArrayLike, error_rate: ArrayLike, sliding_lambda: float) -> np.ndarray:
    """Eq. 6: s = x̃' + λ·x̃.

    Args:
        error: x̃, rad.
        error_rate: x̃', rad/s.
        sliding_lambda: λ, 1/s.

    Returns:
        s, rad/s.
    """
    return np.asarray(error_rate, dtype=float) + sliding_lambda * np.asarray(error, dtype=float)


def control_law(
    s: ArrayLike,
    error_rate: ArrayLike,
    d_hat: ArrayLike,
    m_hat: ArrayLike,
    params: AscParameters,
    reference_accel: ArrayLike = 0.0,
) -> np.ndarray:
    """Eqs. 9 and 22: u = (1/m̂)[−d̂ + x_d'' − λ·x̃' − η·sat(s/φ) − δ·sgn(s)].

    The robust term of Remark 1 is an acceleration bound (it must dominate ε of eq. 13), so it sits
    inside the bracket and is divided by m̂ like the rest.

    Args:
        s: sliding variable, rad/s.
        error_rate: x̃', rad/s.
        d_hat: d̂, rad/s².
        m_hat: m̂, rad/s² per N·m.
        params: gains λ (1/s), η (rad/s²), φ (rad/s), δ (rad/s²).
        reference_accel: x_d'', rad/s².

    Returns:
        u, torque in N·m.
    """
    s = np.asarray(s, dtype=float)
    accel = (
        -np.asarray(d_hat, dtype=float)
        + np.asarray(reference_accel, dtype=float)
        - params.sliding_lambda * np.asarray(error_rate, dtype=float)
        - params.eta * saturation(s / params.phi)
        - params.delta * np.sign(s)
    )
    return accel / np.asarray(m_hat, dtype=float)


def update_weights(
    w_hat: np.ndarray, regressor: np.ndarray, s: ArrayLike, dt: float, q_inv: float, sigma_w: float
) -> np.ndarray:
    """Eqs. 17/24, one forward-Euler step: ŵ ← ŵ + Δt·(Q⁻¹·z̄·s − σ_w·ŵ).

    Args:
        w_hat: ŵ per axis, shape (2, n), rad/s².
        regressor: z̄ per axis, shape (2, n) (z itself for eq. 17).
        s: sliding variable per axis, rad/s, shape (2,).
        dt: sampling period, s.
        q_inv: Q⁻¹ (scalar), 1/s.
        sigma_w: σ_w, 1/s.

    Returns:
        The new ŵ, shape (2, n).
    """
    s = np.asarray(s, dtype=float).reshape(-1, 1)
    return w_hat + dt * (q_inv * regressor * s - sigma_w * w_hat)


def update_mass(
    m_hat: ArrayLike,
    s: ArrayLike,
    u: ArrayLike,
    dt: float,
    rho_inv: ArrayLike,
    sigma_m: float,
    m_lower: ArrayLike,
) -> np.ndarray:
    """Eqs. 18/25, one forward-Euler step with the projection at m_lower.

    m̂ ← m̂ + Δt·(ρ⁻¹·s·u − σ_m·m̂), except that m̂ never goes below m_lower: at the bound the step is taken
    only when s·u > 0 (eq. 18's second and third cases), and a step that would cross the bound stops on it.

    Args:
        m_hat: m̂ per axis, rad/s² per N·m.
        s: sliding variable, rad/s.
        u: control torque, N·m.
        dt: sampling period, s.
        rho_inv: ρ⁻¹ per axis.
        sigma_m: σ_m, 1/s.
        m_lower: lower bound per axis, rad/s² per N·m.

    Returns:
        The new m̂ (≥ m_lower).
    """
    m_hat = np.asarray(m_hat, dtype=float)
    su = np.asarray(s, dtype=float) * np.asarray(u, dtype=float)
    lower = np.asarray(m_lower, dtype=float)
    step = dt * (np.asarray(rho_inv, dtype=float) * su - sigma_m * m_hat)
    at_bound = m_hat <= lower
    step = np.where(at_bound & (su <= 0.0), 0.0, step)
    return np.maximum(m_hat + step, lower)


@dataclass
class SlidingPath:
    """Linear model of the sampled loop from d̂ to s, used to phase-advance the regressor.

    The model: per axis the plant x'' = m·τ − b·q' (so 1/(p(p + b)) from the commanded acceleration
    m̂·u to x), a first-order actuator lag, a zero-order hold at the sampling period T, the command of the
    sample taken at t_k applied from t_k + D·T on; the controller's own finite difference (with its
    low-pass) and gains in the boundary layer. Then α_cmd = −C(z)·x̃ − d̂, s = H(z)·x̃, and
    P(z) = H·G/(1 + G·C) is the transfer from −d̂ (equivalently from d) to s. In the continuous, delay-free
    limit P = 1/(p + η/φ): the paper's eq. 13.

    Attributes:
        num: numerator of P in powers of z⁻¹.
        den: denominator of P in powers of z⁻¹.
        sample_period_s: T, s.
    """

    num: np.ndarray
    den: np.ndarray
    sample_period_s: float
    poles: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def build(cls, params: AscParameters, sample_period_s: float, gain_ratio: float = 1.0) -> SlidingPath:
        """Build P(z) for ``params`` at sampling period ``sample_period_s`` (s).

        Args:
            params: the controller's parameters (λ, η/φ, low-pass, delay, model damping and lag).
            sample_period_s: T, s (> 0).
            gain_ratio: true m over m̂ (1 for the nominal model).

        Raises:
            AscError: T not finite and > 0.
        """
        T = float(sample_period_s)
        if not (math.isfinite(T) and T > 0.0):
            raise AscError(f'sample_period_s: must be finite and > 0, got {sample_period_s!r}')
        b = params.model_damping
        lag = params.model_actuator_lag_s
        if lag > 0.0:
            A = np.array([[0.0, 1.0, 0.0], [0.0, -b, gain_ratio], [0.0, 0.0, -1.0 / lag]])
            B = np.array([[0.0], [0.0], [1.0 / lag]])
        else:
            A = np.array([[0.0, 1.0], [0.0, -b]])
            B = np.array([[0.0], [gain_ratio]])
        n = A.shape[0]
        Cm = np.zeros((1, n))
        Cm[0, 0] = 1.0

        def phi_integral(tau: float) -> tuple[np.ndarray, np.ndarray]:
            block = np.zeros((n + 1, n + 1))
            block[:n, :n] = A
            block[:n, n:] = B
            e = expm(block * tau)
            return e[:n, :n], e[:n, n:]

        delay_int = math.floor(params.loop_delay_frames + 1e-12)
        frac = params.loop_delay_frames - delay_int
        Ad, B_full = phi_integral(T)
        _, B_late = phi_integral((1.0 - frac) * T)  # input of the current sample: held (1 − f)·T
        B_early = B_full - B_late  # input of the previous sample: held f·T at the start
        num_late, den_g = ss2tf(Ad, B_late, Cm, np.zeros((1, 1)))
        num_early, _ = ss2tf(Ad, B_early, Cm, np.zeros((1, 1)))
        # Polynomials in z⁻¹ (ss2tf gives descending powers of z, equal length: divide by z^n).
        ng = np.convolve(np.r_[np.zeros(delay_int), 1.0], num_late[0])
        ng = _poly_add(ng, np.convolve(np.r_[np.zeros(delay_int + 1), 1.0], num_early[0]))
        dg = den_g
        # Derivative filter: y_k = y_{k−1} + a·(x_k − y_{k−1}), a = 1 − exp(−T/τ).
        a = 1.0 if params.derivative_tau_s == 0.0 else 1.0 - math.exp(-T / params.derivative_tau_s)
        df = np.array([1.0, -(1.0 - a)])
        diff = a * np.array([1.0, -1.0]) / T
        lam = params.sliding_lambda
        kv = params.loop_gain
        nh = _poly_add(diff, lam * df)
        nc = _poly_add((kv + lam) * diff, kv * lam * df)
        num = np.convolve(nh, ng)
        den = _poly_add(np.convolve(dg, df), np.convolve(ng, nc))
        num = np.trim_zeros(num, 'b')
        den = np.trim_zeros(den, 'b')
        poles = np.roots(den)
        return cls(num=num, den=den, sample_period_s=T, poles=poles)

    @property
    def stable(self) -> bool:
        """True when every closed-loop pole is inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    @property
    def spectral_radius(self) -> float:
        """Largest closed-loop pole magnitude."""
        return float(np.max(np.abs(self.poles))) if self.poles.size else 0.0

    def response(self, frequency_hz: ArrayLike) -> np.ndarray:
        """P(e^{jωT}) at the given frequencies (Hz); complex, (rad/s) per (rad/s²) = s."""
        f = np.asarray(frequency_hz, dtype=float)
        zinv = np.exp(-2j * math.pi * f * self.sample_period_s)
        return _polyval_zinv(self.num, zinv) / _polyval_zinv(self.den, zinv)


def internal_model_poles(
    params: AscParameters,
    sample_period_s: float,
    frequencies_hz: ArrayLike,
    gain_ratio: float = 1.0,
) -> np.ndarray:
    """Closed-loop poles of the sampled loop together with the ŵ law (the design check of the default).

    With the filtered regressor, the weight law of one pair at ω is, from s to d̂, exactly the linear
    time-invariant filter μ·g·[e^{−jψ}·a/(1 − a) + e^{jψ}·ā/(1 − ā)], a = e^{jωT}·z⁻¹, μ = Q⁻¹·T,
    ψ = arg P(ω), g = 1/|P(ω)| (the adaptive-feedforward equivalence of Elliott's AFC analysis); the constant
    term gives μ·g₀·z⁻¹/(1 − z⁻¹). The loop is s = P·(d − d̂) with the *true* P (``gain_ratio``: true m
    over m̂), the regressor built on the nominal one. Only for ``regressor='filtered'``.

    Args:
        params: controller parameters.
        sample_period_s: T, s.
        frequencies_hz: the basis pair frequencies, Hz.
        gain_ratio: true m over m̂.

    Returns:
        Poles (complex); the law is stable when all are inside the unit circle.
    """
    nominal = SlidingPath.build(params, sample_period_s)
    true = SlidingPath.build(params, sample_period_s, gain_ratio)
    freqs = np.asarray(frequencies_hz, dtype=float)
    mu = params.q_inv * sample_period_s
    resp = nominal.response(np.r_[0.0, freqs])
    # The weight law as a bank of filters from s to d̂, each in state space (the weights are its states);
    # assembled with P in one state matrix, whose eigenvalues are well conditioned (polynomial roots of the
    # product are not: the resonator poles cluster on the unit circle).
    g0 = params.constant_q_ratio * math.copysign(1.0 / abs(resp[0]), resp[0].real)
    filters = [(np.array([0.0, mu * g0]), np.array([1.0, -1.0]))]
    for f, r in zip(freqs, resp[1:]):
        w = 2.0 * math.pi * f * sample_period_s
        psi = float(np.angle(r))
        g = 1.0 / abs(r)
        filters.append((mu * g * np.array([0.0, 2.0 * math.cos(w - psi), -2.0 * math.cos(psi)]),
                        np.array([1.0, -2.0 * math.cos(w), 1.0])))
    ap, bp, cp, dp = _zinv_tf2ss(true.num, true.den)
    blocks = [_zinv_tf2ss(num, den) for num, den in filters]
    nh = sum(blk[0].shape[0] for blk in blocks)
    ah = np.zeros((nh, nh))
    bh = np.zeros((nh, 1))
    ch = np.zeros((1, nh))
    i = 0
    for a_i, b_i, c_i, d_i in blocks:
        k = a_i.shape[0]
        if np.any(d_i != 0.0):
            raise AscError('internal_model_poles: weight filters must be strictly proper')
        ah[i:i + k, i:i + k] = a_i
        bh[i:i + k] = b_i
        ch[:, i:i + k] = c_i
        i += k
    npl = ap.shape[0]
    closed = np.zeros((npl + nh, npl + nh))
    closed[:npl, :npl] = ap
    closed[:npl, npl:] = -bp @ ch
    closed[npl:, :npl] = bh @ cp
    closed[npl:, npl:] = ah - bh @ dp @ ch
    return np.linalg.eigvals(closed)


def _zinv_tf2ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space of b(z⁻¹)/a(z⁻¹) (both padded to one length: then they read as descending powers of z)."""
    n = max(num.size, den.size)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', BadCoefficients)  # leading zeros of a strictly proper numerator
        return tf2ss(np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size)))


class DacModulator:
    """Time-weighted first-order error-feedback (sigma-delta) requantiser onto the D/A grid.

    The modulator integrates the torque error actually held, e ← e + (u_wanted − output)·Δt, and picks
    the D/A code nearest to u + e/h for the next hold of expected length h. The codes then average to u
    and the quantisation error has the spectrum of a first difference (zero at DC): with the joint-state
    calls at 100 Hz the error left below 1 Hz is negligible, where a plain D/A leaves a correlated
    error of up to half a code. Calls at the same instant (a vision update and a joint-state sample, in
    either order) hold nothing between them, so their order does not matter.

    Args:
        bits: D/A resolution, bits (≥ 1).
        full_scale: full scale per axis, N·m (codes span ±full_scale like the hardware's converter).
    """

    def __init__(self, bits: int, full_scale: ArrayLike) -> None:
        """Set up the grid."""
        if bits < 1:
            raise AscError(f'dac_bits: must be >= 1 for a modulator, got {bits}')
        self.full_scale = np.asarray(full_scale, dtype=float)
        self.lsb = 2.0 * self.full_scale / 2**bits
        self._code_min = -(2 ** (bits - 1))
        self._code_max = 2 ** (bits - 1) - 1
        self.reset()

    def reset(self) -> None:
        """Forget the accumulated error and the time."""
        self._error = np.zeros_like(self.full_scale)
        self._out = np.zeros_like(self.full_scale)
        self._time: float | None = None
        self._periodic_time: float | None = None
        self.hold_s: float | None = None

    @property
    def periodic_time(self) -> float | None:
        """Time of the last periodic (joint-state) call, s (None before the first)."""
        return self._periodic_time

    def quantise(self, u: ArrayLike) -> np.ndarray:
        """The D/A code nearest to ``u`` (N·m), as a torque (N·m)."""
        codes = np.minimum(np.maximum(np.round(np.asarray(u, dtype=float) / self.lsb), self._code_min),
                           self._code_max)
        return codes * self.lsb

    def step(self, now: float, held_wanted: ArrayLike, next_wanted: ArrayLike, periodic: bool) -> np.ndarray:
        """Account for the output held since the last call and choose the next one.

        Args:
            now: current time, s (clamped to be non-decreasing).
            held_wanted: the torque wanted while the previous output was held, N·m.
            next_wanted: the torque wanted from now on, N·m.
            periodic: a joint-state call (its intervals set the expected hold h).

        Returns:
            The torque to output now, N·m, on the D/A grid.
        """
        if periodic:
            if self._periodic_time is not None and now > self._periodic_time:
                interval = now - self._periodic_time
                previous = interval if self.hold_s is None else self.hold_s
                self.hold_s = previous + 0.1 * (interval - previous)
            self._periodic_time = now
        if self._time is not None:
            dt = max(0.0, now - self._time)
            self._error = self._error + (np.asarray(held_wanted, dtype=float) - self._out) * dt
        self._time = now if self._time is None else max(self._time, now)
        hold = self.hold_s if self.hold_s else 0.01
        wanted = np.asarray(next_wanted, dtype=float) + self._error / hold
        out = self.quantise(wanted)
        # In saturation the error cannot be paid back: drop it rather than wind up.
        self._error = np.where(np.abs(wanted) < self.full_scale, self._error, 0.0)
        self._out = out
        return out.copy()


def _poly_add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.size, b.size)
    return np.pad(a, (0, n - a.size)) + np.pad(b, (0, n - b.size))


def _polyval_zinv(c: np.ndarray, zinv: np.ndarray) -> np.ndarray:
    out = np.zeros_like(zinv, dtype=complex)
    for coeff in c[::-1]:
        out = out * zinv + coeff
    return out


class AdaptiveSlidingController:
    """The ASC of eqs. 6-25 for both axes, with the AxisController protocol of docs/architecture.md.

    Args:
        params: the parameters (see :class:`AscParameters`, :data:`ASC_PRESETS`).

    Attributes:
        estimates: 'm_hat' (rad/s² per N·m), 'd_hat' (rad/s²), 's' (rad/s), 'u' (N·m) per axis [pan, tilt].
        lost_samples: number of samples with the target lost since the last reset.
        relocks: number of re-lock phases started since the last reset.
    """

    def __init__(self, params: AscParameters | None = None) -> None:
        """Create the controller in its reset state."""
        self.params = params if params is not None else DEFAULT
        p = self.params
        if p.basis == 'fixed':
            self._fixed = FourierBasis(p.n_terms, p.fundamental_hz)
            self._adaptive: FrequencyAdaptiveBasis | None = None
            self._n = self._fixed.size
        else:
            self._adaptive = FrequencyAdaptiveBasis(p.tone_slots)
            self._n = self._adaptive.size
        self._estimator = (
            FrequencyEstimator(p.frequency_parameters(), channels=N_AXES) if self._adaptive else None
        )
        self._path: SlidingPath | None = None
        self._rotation: tuple[tuple[Any, ...], tuple[np.ndarray, float, np.ndarray, np.ndarray]] | None = None
        self._modulator = DacModulator(p.dac_bits, p.dac_full_scale) if p.dac_bits > 0 else None
        self._relock_params = p.replace(sliding_lambda=p.relock_lambda, eta=p.relock_eta)
        self._torque_limit = np.asarray(p.torque_limit, dtype=float)
        self._limited = self._torque_limit > 0.0
        self.reset()

    # -- protocol ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all state: ŵ = 0, m̂ = m_hat0, no previous sample, zero torque, basis and estimator."""
        p = self.params
        self.w_hat = np.zeros((N_AXES, self._n))
        self.m_hat = np.asarray(p.m_hat0, dtype=float).copy()
        self._u = np.zeros(N_AXES)
        self._prev_t: float | None = None
        self._prev_error: np.ndarray | None = None
        self._rate = np.zeros(N_AXES)
        self._period_estimate: float | None = None
        self._reference = (np.zeros(N_AXES), np.zeros(N_AXES), np.zeros(N_AXES))
        self._estimate_at: float | None = None
        if self._adaptive is not None:
            self._adaptive.reset()
            self._missing = np.zeros(self._adaptive.slots, dtype=int)
            self._slot_axes = np.ones((self._adaptive.slots, N_AXES), dtype=bool)
        if self._estimator is not None:
            self._estimator.reset()
        if self._modulator is not None:
            self._modulator.reset()
        self.lost_samples = 0
        self.samples = 0
        self.relocks = 0
        self._locked = False   # a found sample has been used since the reset
        self._lost = False     # target lost (or a gap in the input) since the last found sample
        self._relock_start: float | None = None   # capture stamp of the re-lock, while the transient lasts
        self._settled = 0
        self._level_ms: np.ndarray | None = None   # running mean square of x̃ (rad²), held while re-locking
        self.estimates: dict[str, np.ndarray] = {
            'm_hat': self.m_hat.copy(),
            'd_hat': np.zeros(N_AXES),
            's': np.zeros(N_AXES),
            'u': np.zeros(N_AXES),
        }

    def set_reference(
        self, x_d: ArrayLike, x_d_rate: ArrayLike = (0.0, 0.0), x_d_accel: ArrayLike = (0.0, 0.0)
    ) -> None:
        """Set the desired camera angle x_d (rad), rate (rad/s) and acceleration (rad/s²); default 0."""
        ref = tuple(np.asarray(v, dtype=float).reshape(N_AXES).copy() for v in (x_d, x_d_rate, x_d_accel))
        if not all(np.all(np.isfinite(v)) for v in ref):
            raise AscError('set_reference: finite values expected')
        self._reference = ref  # type: ignore[assignment]

    def inner_command(self, t: float, joint_angle: np.ndarray, joint_rate: np.ndarray) -> np.ndarray:
        """The held torque u (N·m): the ASC has no inner loop.

        With ``dac_bits`` > 0 the held u goes through the D/A modulator, so successive calls may return
        neighbouring D/A codes whose average is u. Only these calls (periodic, each output held one
        joint-state period) set its expected hold time.
        """
        del joint_angle, joint_rate
        if self._modulator is None:
            return self._u.copy()
        return self._modulator.step(float(t), self._u, self._u, periodic=True)

    def update(self, t: float, error: np.ndarray, joint_angle: np.ndarray, found: bool) -> np.ndarray:
        """Run the law on one vision sample.

        Args:
            t: capture stamp of the sample, s.
            error: measured camera angle x (image angles times image_sign), rad, shape (2,); NaN = lost.
            joint_angle: RVDT angle q at the capture instant, rad, shape (2,).
            found: the tracker found the target.

        Returns:
            Torque u [pan, tilt], N·m, to apply from now until the next sample.
        """
        p = self.params
        held = self._u.copy()
        error = np.asarray(error, dtype=float).reshape(N_AXES)
        joint_angle = np.asarray(joint_angle, dtype=float).reshape(N_AXES)
        t = float(t)
        if not math.isfinite(t) or (self._prev_t is not None and t <= self._prev_t):
            return self._u.copy()  # a stale or repeated stamp: keep the command
        dt = None if self._prev_t is None else t - self._prev_t
        self._prev_t = t
        self.samples += 1
        if dt is not None and self._period_estimate is not None and dt > p.gap_frames * self._period_estimate:
            # A gap in the input (stale vision): nothing is differenced or adapted across it, and the
            # sampling period estimate is left alone; the next sample is handled as a re-lock.
            dt = None
            self._prev_error = None
            self._lost = self._lost or self._locked
        if dt is not None:
            self._track_period(dt)
        if self._adaptive is not None:
            self._adaptive.advance(t)
        x_d, x_d_rate, x_d_accel = self._reference
        if not found or not np.isfinite(error).all():
            # Lost target: zero torque, frozen adaptation, restart the finite difference on re-lock.
            self.lost_samples += 1
            self._prev_error = None
            self._lost = self._lost or self._locked
            self._relock_start = None
            self._u = np.zeros(N_AXES)
            self.estimates['u'] = self._u.copy()
            if self._modulator is not None:
                self._modulator.reset()
            return self._u.copy()
        if self._lost and p.relock_timeout_s > 0.0:
            self._relock_start = t
            self._settled = 0
            self.relocks += 1
        self._lost = False
        self._locked = True
        relocking = self._relock_start is not None
        gains = self._relock_params if relocking else p
        x_tilde = error - x_d
        first = self._prev_error is None or dt is None
        if first:
            self._rate = np.zeros(N_AXES)
        else:
            raw = (x_tilde - self._prev_error) / dt - x_d_rate
            if p.derivative_tau_s > 0.0:
                a = 1.0 - math.exp(-dt / p.derivative_tau_s)
                self._rate = self._rate + a * (raw - self._rate)
            else:
                self._rate = raw
        self._prev_error = x_tilde
        if self._estimator is not None and not relocking and np.isfinite(joint_angle).all():
            self._estimator.add(t, error - joint_angle)
            self._estimate_at = t            # the estimate itself waits for after_update()
        z = self._basis_vector(t)
        s = sliding_surface(x_tilde, self._rate, gains.sliding_lambda)
        d_hat = self.w_hat @ z
        u = control_law(s, self._rate, d_hat, self.m_hat, gains, x_d_accel)
        limit = self._torque_limit
        u = np.where(self._limited, np.minimum(np.maximum(u, -limit), limit), u)
        if not np.isfinite(u).all():
            u = np.zeros(N_AXES)
        if relocking:
            self._relock_progress(t, x_tilde)
        else:
            self._track_level(x_tilde, dt)
        if not relocking and not first:
            # Adaptation on the sample just used (s_k, z_k, u_k), at the measured period.
            if p.adapt_weights:
                self.w_hat = update_weights(self.w_hat, self._regressor(z), s, dt, p.q_inv, p.sigma_w)
            if p.adapt_mass:
                self.m_hat = update_mass(self.m_hat, s, u, dt, p.rho_inv, p.sigma_m, p.m_lower)
        self._u = u
        self.estimates = {'m_hat': self.m_hat.copy(), 'd_hat': d_hat, 's': s, 'u': u.copy()}
        return self._modulated(t, held)

    def after_update(self) -> None:
        """The part of the last :meth:`update` its torque does not need: the frequency estimate.

        A re-estimate (every ``freq_update_interval_s``, a least-squares fit over the window: 1–10 ms, the
        rest of an update is about 0.1 ms) places its tones in the basis for the next sample. A node calls
        this after publishing the torque, so the estimate is off the image → command path; the in-process
        harness calls it right after :meth:`update`, so both run the same sequence.
        """
        t, self._estimate_at = self._estimate_at, None
        if t is not None and self._estimator is not None and self._estimator.poll(t):
            self._place_tones(self._estimator.frequencies_hz, self._estimator.channel_mask)

    def _modulated(self, t: float, held: np.ndarray) -> np.ndarray:
        """The torque to apply now: u itself, or its D/A code from the modulator.

        The vision sample of stamp t is being handled at about t + loop_delay_frames·T (the same
        assumption as the path model); that is "now" for the modulator.
        """
        if self._modulator is None:
            return self._u.copy()
        period = self._period_estimate or 0.0
        now = t + self.params.loop_delay_frames * period
        last = self._modulator.periodic_time
        if last is not None:
            # Never more than one hold past the last joint-state call: a sample handled sooner after its
            # capture than the delay assumes (no vision latency) must not credit a hold that has not
            # happened, which would put the modulator's error out of step with the outputs.
            now = min(now, last + (self._modulator.hold_s or 0.01))
        return self._modulator.step(now, held, self._u, periodic=False)

    @property
    def relocking(self) -> bool:
        """True while the re-lock transient after a target loss lasts (recovery gains, adaptation frozen)."""
        return self._relock_start is not None

    # -- internals -----------------------------------------------------------------------------------
    def _relock_progress(self, t: float, x_tilde: np.ndarray) -> None:
        """End the re-lock transient once |x̃| has settled (or at the timeout); it ends after this sample."""
        p = self.params
        bound = p.relock_settle_rad
        if self._level_ms is not None:
            bound = max(bound, p.relock_settle_ratio * math.sqrt(float(np.max(self._level_ms))))
        self._settled = self._settled + 1 if (np.abs(x_tilde) <= bound).all() else 0
        assert self._relock_start is not None
        if self._settled >= p.relock_settle_samples or t - self._relock_start >= p.relock_timeout_s - 1e-9:
            self._relock_start = None

    def _track_level(self, x_tilde: np.ndarray, dt: float | None) -> None:
        """Running mean square of x̃ per axis (rad²), the level a re-lock transient has to get back to."""
        if self._level_ms is None or dt is None:
            if self._level_ms is None:
                self._level_ms = x_tilde**2
            return
        a = 1.0 - math.exp(-dt / self.params.relock_level_tau_s)
        self._level_ms = self._level_ms + a * (x_tilde**2 - self._level_ms)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Frequencies of the basis pairs now in use, Hz (active ones only for the adaptive basis)."""
        if self._adaptive is None:
            return self._fixed.frequencies_hz()
        return self._adaptive.frequencies_hz()[self._adaptive.active]

    @property
    def path(self) -> SlidingPath | None:
        """The loop model behind the filtered regressor (None before the period is known)."""
        return self._path

    def _track_period(self, dt: float) -> None:
        est = self._period_estimate
        self._period_estimate = dt if est is None else est + 0.05 * (min(dt, 4.0 * est) - est)
        if self.params.regressor != 'filtered':
            return
        T = self._period_estimate
        if self._path is None or abs(T - self._path.sample_period_s) > 0.05 * self._path.sample_period_s:
            self._path = SlidingPath.build(self.params, T)

    def _basis_vector(self, t: float) -> np.ndarray:
        if self._adaptive is None:
            return self._fixed.evaluate(t)
        return self._adaptive.evaluate()

    def _pair_frequencies(self) -> tuple[np.ndarray, np.ndarray]:
        if self._adaptive is None:
            f = self._fixed.frequencies_hz()
            return f, np.ones(f.size, dtype=bool)
        return self._adaptive.frequencies_hz(), self._adaptive.active

    def _path_rotation(self, freqs: np.ndarray, active: np.ndarray
                       ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """1/|P|, the sign of P(1), cos and sin of arg P at the pair frequencies (Hz), for the regressor.

        Kept until the path or the pair frequencies change (every ``freq_update_interval_s`` at most):
        the same values as computed afresh, without the complex polynomial evaluations per sample.
        """
        key = (self._path, freqs.tobytes(), active.tobytes())
        cached = self._rotation
        if cached is None or cached[0][0] is not key[0] or cached[0][1:] != key[1:]:
            assert self._path is not None
            resp = self._path.response(np.r_[0.0, freqs])
            gain = 1.0 / np.maximum(np.abs(resp), 1e-9)
            phase = np.angle(resp)
            cached = (key, (gain, math.copysign(1.0, resp[0].real), np.cos(phase[1:]), np.sin(phase[1:])))
            self._rotation = cached
        return cached[1]

    def _regressor(self, z: np.ndarray) -> np.ndarray:
        """z̄: z itself (eq. 17), or z filtered by the path P (rotated by arg P, scaled by 1/|P|)."""
        if self.params.regressor == 'plain' or self._path is None:
            if self.params.constant_q_ratio == 1.0:
                return np.array((z, z), dtype=float)
            plain = np.array(z, dtype=float)
            plain[0] *= self.params.constant_q_ratio
            return np.array((plain, plain))
        freqs, active = self._pair_frequencies()
        gain, sign0, cp, sp = self._path_rotation(freqs, active)
        zbar = np.empty_like(z)
        zbar[0] = z[0] * gain[0] * sign0 * self.params.constant_q_ratio
        c, s = z[1::2], z[2::2]
        # Rotate each pair by +arg P: (√2 cos φ, √2 sin φ) → (√2 cos(φ + ψ), √2 sin(φ + ψ)).
        zbar[1::2] = gain[1:] * (c * cp - s * sp) * active
        zbar[2::2] = gain[1:] * (s * cp + c * sp) * active
        if self._adaptive is None or self._slot_axes.all():
            return np.array((zbar, zbar))   # one row per axis (N_AXES = 2); cheaper than broadcast_to
        per_axis = np.tile(zbar, (N_AXES, 1))
        per_axis[:, 1::2] *= self._slot_axes.T
        per_axis[:, 2::2] *= self._slot_axes.T
        return per_axis

    def _place_tones(self, frequencies: np.ndarray, axes: np.ndarray | None = None) -> None:
        """Assign estimated frequencies to basis slots.

        A slot already near an estimate follows it (phase and weights kept: d̂ stays continuous); a new
        estimate takes a free slot with zero weights; a slot whose tone is missing keeps adapting on its
        frequency and is released after ``freq_drop_after`` estimates in a row without it. ``axes``
        (K, 2) bool, from :attr:`FrequencyEstimator.channel_mask`, says on which axes each tone stands
        out of the broadband motion: a slot's weights adapt only there (elsewhere they are held).
        """
        if axes is None or np.shape(axes) != (len(frequencies), N_AXES):
            axes = np.ones((len(frequencies), N_AXES), dtype=bool)
        axes_of = {float(f): np.asarray(row, dtype=bool) for f, row in zip(frequencies, axes)}
        basis = self._adaptive
        assert basis is not None
        current = basis.frequencies_hz()
        active = basis.active
        taken: dict[int, float] = {}
        pending = []
        for f in sorted(float(v) for v in frequencies):
            candidates = [i for i in range(basis.slots) if active[i] and i not in taken]
            best = min(candidates, key=lambda i: abs(current[i] - f)) if candidates else None
            if best is not None and abs(current[best] - f) <= 0.1 * f + 0.02:
                taken[best] = f
            else:
                pending.append(f)
        for f in pending:
            free = [i for i in range(basis.slots) if not active[i] and i not in taken]
            if not free:
                # Reuse the slot missing longest, if any is missing at all.
                missing = [i for i in range(basis.slots) if i not in taken and self._missing[i] > 0]
                if not missing:
                    break
                free = [max(missing, key=lambda i: self._missing[i])]
            idx = free[0]
            taken[idx] = f
            self.w_hat[:, 1 + 2 * idx:3 + 2 * idx] = 0.0
        for i in range(basis.slots):
            if i in taken:
                basis.set_slot(i, taken[i])
                self._missing[i] = 0
                self._slot_axes[i] = axes_of[taken[i]]
            elif active[i]:
                self._missing[i] += 1
                if self._missing[i] >= self.params.freq_drop_after:
                    basis.set_slot(i, None)
                    self.w_hat[:, 1 + 2 * i:3 + 2 * i] = 0.0
                    self._missing[i] = 0
