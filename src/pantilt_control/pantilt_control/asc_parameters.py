"""Parameters of the adaptive sliding controller (ASC, the paper's Section 3.2) and its presets, ROS-free.

:class:`AscParameters` carries every validated value the laws (:mod:`pantilt_control.sliding_laws`), the
sampled-loop model (:mod:`pantilt_control.sampled_loop`), the D/A modulator
(:mod:`pantilt_control.dac_modulator`) and the controller (:mod:`pantilt_control.asc`) read;
:data:`ASC_PRESETS` names the shipped sets (the paper's Section 4 values, the defaults, the fixed basis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from pantilt_control.frequency import FrequencyEstimatorParameters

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
        freq_update_s: interval between two frequency estimates, s. 0.5 with ``freq_min_span_s`` 3 (issue
            14; before: 1.0 and 6.0) puts the first basis pair on a clean tone about 3.5 s after switch-on
            instead of 7 s: −20 dB 15.2-17.9 s after switch-on instead of 18.9-23.0 s on the paper cases,
            every cell within 0.1 dB, the sea state and the off-harmonic tones unchanged (docs/beyond.md).
        freq_min_span_s: data span before the first frequency estimate, s (≤ freq_window_s).
        freq_drop_after: a basis slot whose tone is missing from this many estimates in a row is
            released (its weights zeroed); until then it keeps adapting on its last frequency.
        freq_min_hz: lowest frequency searched, Hz (issue 14: 0.04, before 0.08; a 0.05 Hz tone then gets
            a pair: 33 dB instead of 15 dB).
        freq_max_hz: highest frequency searched, Hz (issue 14: 2.6, a quarter of 10 frames/s and a margin;
            before 1.2, which left tones of 1.5-2.5 Hz to the feedback: −2 to 0 dB, now 26-42 dB). Raise
            it with a faster camera.
        freq_min_amplitude_rad: a tone is accepted when its amplitude on some axis reaches this, rad.
        freq_relative_amplitude: … and this share of the strongest tone's amplitude, 1.
        freq_max_gap_s: a hole longer than this in the estimator's samples (a target loss and its re-lock
            transient) restarts its window, s; the basis keeps its frequencies until the window has
            refilled ``freq_min_span_s``.
        constant_q_ratio: the constant basis term adapts at this multiple of ``q_inv``, 1 (0 < ratio ≤ 20;
            Q of eq. 17 per term, which the paper leaves open). Above 1 it is integral action against a
            torque error that wanders at low frequency: on the Dynamixel rig, whose servo codes the hardware
            dithers, 10 with λ = 1 (docs/hardware.md, third series); 30 oscillated there.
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
        freq_change_ratio: the estimator's change detection (``change_ratio`` of
            :class:`~pantilt_control.frequency.FrequencyEstimatorParameters`): the window restarts when the
            base angle departs from the last estimate's model by this many times its residual (0 = off).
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
        warm_start: a basis pair newly placed on a tone starts from the weights that cancel it, computed
            from the base angle θ̂ = x̃ − q the estimator buffered (a least-squares fit of its complex
            amplitude over the last ``warm_start_window_s``, turned into the acceleration θ'' + b·θ' the
            motor must supply and advanced by the loop's delay, hold and actuator lag), instead of zero;
            the ŵ law then corrects what the fit missed (adaptive basis only). Off by default: measured on
            the paper cases it shortens the 0.6 Hz switch-on (−20 dB after 11.0 s instead of 17.3 s) but
            lengthens others (0.4 + 0.6 Hz 23.3 s instead of 19.1 s): the loop's own transient after the
            step in d̂ then dominates (docs/beyond.md).
        warm_start_window_s: the data the warm start fits, s (> 0; at most what the estimator holds).
        inner_feedforward: between two vision samples the disturbance term of eq. 9 follows the basis at
            each joint-state call (u − (ŵ·z(t − D) − d̂_k)/m̂, D the loop delay) instead of being held
            from the last sample. A lost or late frame then holds only the feedback terms: on the
            Dynamixel rig three lost frames in 20 s cost 45.1 dB instead of 28.5 (clean: 57.8 dB instead
            of 58.9; ``ros2_ws/bench/bench_lost_frames.py``, docs/hardware.md); on the reference rig
            (paper-yaw-0.5) three lost frames in 30 s 45.4 dB instead of 23.7, clean 58.4 dB either way.
            On by default since 2026-12-25 (docs/asc.md); the paper preset holds the torque (the
            paper's zero-order hold).
        lost_hold_hz: while the target is lost the joints are held by a PD loop on the RVDT angles and
            rates (:class:`pantilt_control.inner_loop.InnerPositionLoop`, the AVC's inner loop, at every
            joint-state sample) of this natural frequency, Hz, damping 0.7, divided by m̂: at q_k − x̃_k,
            the joint angle that would have centred the target on the last found sample (else the joint
            angle when the loss began), within the torque the rig can give (``torque_limit``, else the D/A
            full scale). 0 = zero torque while lost, as the product did before 2026-12-25 (the paper says
            nothing of a lost target): a joint then coasts at the rate it had (12° from 6°/s on the
            reference rig's 0.5 1/s of friction), and a target lost because the camera ran off is not
            seen again (docs/reliability.md). Default 3.2 Hz, the AVC inner loop's.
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
    freq_update_s: float = 0.5
    freq_min_span_s: float = 3.0
    freq_drop_after: int = 5
    freq_min_hz: float = 0.04
    freq_max_hz: float = 2.6
    freq_min_amplitude_rad: float = 2.0e-4
    freq_relative_amplitude: float = 0.03
    freq_max_gap_s: float = 1.0
    constant_q_ratio: float = 1.0
    freq_min_purity_db: float = 10.0
    freq_max_incoherence: float = 0.4
    freq_min_persistence: int = 10
    freq_change_ratio: float = 20.0
    relock_lambda: float = 1.5
    relock_eta: float = 1.5
    relock_settle_rad: float = 3.0e-4
    relock_settle_ratio: float = 1.5
    relock_level_tau_s: float = 2.0
    relock_settle_samples: int = 5
    relock_timeout_s: float = 10.0
    gap_frames: float = 3.0
    warm_start: bool = False
    warm_start_window_s: float = 10.0
    inner_feedforward: bool = True
    lost_hold_hz: float = 3.2

    def __post_init__(self) -> None:
        """Validate every field.

        Raises:
            AscError: a field out of range, naming the field and the reason.
        """
        for name in ('sliding_lambda', 'eta', 'phi', 'q_inv', 'fundamental_hz', 'relock_lambda', 'relock_eta',
                     'relock_level_tau_s', 'warm_start_window_s'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise AscError(f'{name}: must be finite and > 0, got {value!r}')
        for name in ('delta', 'sigma_w', 'sigma_m', 'derivative_tau_s', 'loop_delay_frames', 'model_damping',
                     'model_actuator_lag_s', 'relock_settle_rad', 'relock_settle_ratio', 'relock_timeout_s',
                     'lost_hold_hz'):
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
        if not (isinstance(ratio, int | float) and math.isfinite(ratio) and 0.0 < ratio <= 20.0):
            raise AscError(f"constant_q_ratio: must be in (0, 20], got {ratio!r}")
        if self.n_terms % 2 == 0:
            raise AscError(f'n_terms: must be odd (a constant plus cosine/sine pairs), got {self.n_terms}')
        for name in ('adapt_weights', 'adapt_mass', 'warm_start', 'inner_feedforward'):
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
            change_ratio=self.freq_change_ratio,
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
    lost_hold_hz=0.0,
    inner_feedforward=False,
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
