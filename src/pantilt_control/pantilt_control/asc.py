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
- while the target is lost (``found`` False or a NaN error) adaptation is frozen and the joints are held by
  the PD loop of :mod:`pantilt_control.inner_loop` at the angle that centred the target last
  (``lost_hold_hz``; 0 = zero torque, the paper preset); the first sample after re-lock restarts the finite
  difference. Then the re-lock transient (the loop
  bringing back the angle the joint coasted to) runs with faster sliding gains λ_r, η_r, with ŵ and m̂
  frozen and the frequency estimator not fed, until |x̃| has settled (``relock_*`` parameters); a gap in
  the stamps (stale input) is handled like a loss.

With ``basis='adaptive'`` the harmonics of a fixed fundamental are replaced by cosine/sine pairs placed on
the disturbance frequencies estimated online from the base angle θ̂ = x̃ − q
(:mod:`pantilt_control.frequency`), with phase continuity.

The parameters live in :mod:`pantilt_control.asc_parameters`, the laws in :mod:`pantilt_control.sliding_laws`,
the loop model in :mod:`pantilt_control.sampled_loop`, the D/A modulator in
:mod:`pantilt_control.dac_modulator`; every name is importable from here as before.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pantilt_control.asc_parameters import (
    ASC_PRESETS,
    BASIS_KINDS,
    DEFAULT,
    FIXED_BASIS,
    N_AXES,
    PAPER,
    REGRESSORS,
    AscError,
    AscParameters,
    preset,
)
from pantilt_control.basis import FourierBasis, FrequencyAdaptiveBasis
from pantilt_control.dac_modulator import DacModulator
from pantilt_control.frequency import FrequencyEstimator
from pantilt_control.inner_loop import InnerLoopParameters, InnerPositionLoop
from pantilt_control.sampled_loop import SlidingPath, internal_model_poles
from pantilt_control.sliding_laws import (
    control_law,
    saturation,
    sliding_surface,
    update_mass,
    update_weights,
)

__all__ = [
    'ASC_PRESETS',
    'BASIS_KINDS',
    'DEFAULT',
    'FIXED_BASIS',
    'N_AXES',
    'PAPER',
    'REGRESSORS',
    'AdaptiveSlidingController',
    'AscError',
    'AscParameters',
    'DacModulator',
    'SlidingPath',
    'control_law',
    'internal_model_poles',
    'preset',
    'saturation',
    'sliding_surface',
    'update_mass',
    'update_weights',
]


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
        self._wanted = self._u.copy()    # the torque last handed to the modulator (held since), N·m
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
        self._hold: InnerPositionLoop | None = None   # the joint hold while the target is lost
        self._hold_target: np.ndarray | None = None   # q_k − x̃_k of the last found sample, rad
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
        """The held torque u (N·m), or the joint hold's while the target is lost (``lost_hold_hz``).

        Joint angle (rad) and rate (rad/s) at ``t`` (s) are read only by the hold: the law of eqs. 6–25
        has no inner loop.

        With ``dac_bits`` > 0 the held u goes through the D/A modulator, so successive calls may return
        neighbouring D/A codes whose average is u. Only these calls (periodic, each output held one
        joint-state period) set its expected hold time.
        """
        if self._hold is not None:
            u = self._hold.command(joint_angle, joint_rate, float(t))
        elif self.params.inner_feedforward:
            u = self._u + self._feedforward_change(float(t))
        else:
            u = self._u
        held, self._wanted = self._wanted, u.copy()
        if self._modulator is None:
            return u.copy()
        return self._modulator.step(float(t), held, u, periodic=True)

    def _feedforward_change(self, t: float) -> np.ndarray:
        """``inner_feedforward``: −(ŵ·z(t − D) − d̂_k)/m̂, the change of eq. 9's d̂ term since the last sample.

        D = ``loop_delay_frames`` × T: a sample of stamp t_k is applied at about t_k + D, so at joint-state
        time t the basis is evaluated at t − D. Zero before the first sample, while the target is lost or
        the torque is clipped (the law's output is then not the bracket of eq. 9).
        """
        T = self._period_estimate
        d_k = self.estimates.get('d_hat')
        if not T or d_k is None or self._prev_t is None or not np.any(self._u):
            return np.zeros(N_AXES)
        at = t - self.params.loop_delay_frames * T
        z = self._fixed.evaluate(at) if self._adaptive is None else self._adaptive.evaluate_ahead(at)
        change = -(self.w_hat @ z - d_k) / self.m_hat
        limit = self._torque_limit
        clipped = self._limited & (np.abs(self._u) >= limit)
        change = np.where(clipped, 0.0, change)
        return change if np.isfinite(change).all() else np.zeros(N_AXES)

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
        held = self._wanted.copy()       # what was wanted while the last output was held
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
            # Lost target: frozen adaptation, the joints held (or zero torque), restart the finite
            # difference on re-lock.
            self.lost_samples += 1
            self._prev_error = None
            self._lost = self._lost or self._locked
            self._relock_start = None
            self._u = np.zeros(N_AXES)
            if self._modulator is not None:
                self._modulator.reset()
            held_torque = self._start_hold(joint_angle)
            self._wanted = held_torque.copy()
            self.estimates['u'] = held_torque.copy()
            return held_torque
        if self._lost and p.relock_timeout_s > 0.0:
            self._relock_start = t
            self._settled = 0
            self.relocks += 1
        self._lost = False
        self._locked = True
        self._hold = None
        if np.isfinite(joint_angle).all():
            self._hold_target = joint_angle - (error - x_d)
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
        self._wanted = self._u.copy()
        return self._modulated(t, held)

    def after_update(self) -> None:
        """The part of the last :meth:`update` its torque does not need: the frequency estimate.

        A re-estimate (every ``freq_update_s``, a least-squares fit over the window: 1–10 ms, the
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
    def _start_hold(self, joint_angle: np.ndarray) -> np.ndarray:
        """Target lost: hold the joints (``lost_hold_hz``); the torque for now, N·m (zero at first).

        The PD loop of :class:`InnerPositionLoop` with ω = 2π·``lost_hold_hz``, K_p = ω², K_d = 1.4·ω − b
        (damping 0.7 with the model friction b), divided by m̂, clipped to m̂ times the torque the rig can
        give; its reference is q_k − x̃_k of the last found sample (the joint angle that centred the
        target then), else the joint angle now. Started once per loss; re-lock ends it.
        """
        p = self.params
        if p.lost_hold_hz <= 0.0:
            return np.zeros(N_AXES)
        if self._hold is None:
            omega = 2.0 * math.pi * p.lost_hold_hz
            bound = np.where(self._limited, self._torque_limit,
                             np.asarray(p.dac_full_scale, dtype=float) if p.dac_bits > 0 else np.inf)
            accel = float(np.min(bound * self.m_hat))
            self._hold = InnerPositionLoop(InnerLoopParameters(
                kp=omega * omega, kd=max(1.4 * omega - p.model_damping, 0.0),
                m_nominal=(float(self.m_hat[0]), float(self.m_hat[1])), coupling_nominal=0.0,
                accel_limit=accel if math.isfinite(accel) else 1e9, reference_limit_rad=math.pi))
            target = self._hold_target
            if target is None or not np.isfinite(target).all():
                target = joint_angle if np.isfinite(joint_angle).all() else None
            self._hold.hold(target)
        return self._hold.command_last()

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
    def estimator_counts(self) -> dict[str, int]:
        """The frequency estimator's window restarts (empty for the fixed basis).

        ``freq_changes``: a change of the disturbance seen; ``freq_gaps``: a gap in the samples.
        """
        if self._estimator is None:
            return {}
        return {'freq_changes': self._estimator.changes, 'freq_gaps': self._estimator.restarts}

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

        Kept until the path or the pair frequencies change (every ``freq_update_s`` at most):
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
        placed: list[int] = []     # slots newly put on a tone: zero or warm-started weights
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
            placed.append(idx)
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
        if placed and self.params.warm_start:
            self._warm_start(placed)

    def _warm_start(self, slots: list[int]) -> None:
        """Set the weights of newly placed ``slots`` to those that cancel their tones (``warm_start``).

        The base angle θ̂ the estimator buffered is fitted, over the last ``warm_start_window_s``, by a
        constant, a trend and one cosine/sine pair per active slot frequency (times from now, so the
        complex amplitude Θ is the tone's at the basis time). The motor must supply the acceleration
        D = (−ω² + jbω)·Θ (q = −θ in x'' = θ'' + m·u − b·q'); the torque of a sample is applied from
        loop_delay_frames·T after it, held T (not with ``inner_feedforward``, whose d̂ follows the basis
        between samples: the hold factor is then 1), through the actuator lag, so d̂ must lead by that path:
        D̂ = D / (e^{−jωDT}·(1 − e^{−jωT})/(jωT)·1/(1 + jωτ)). With the slot's phase φ now,
        d̂ = √2·(w_c cos φ + w_s sin φ) = Re{D̂·e^{j(φ' − φ)}} gives w_c = Re C/√2, w_s = −Im C/√2 for
        C = D̂·e^{−jφ}. Only the axes on which the tone stands out get weights.
        """
        basis = self._adaptive
        if basis is None or self._estimator is None or not self._period_estimate:
            return
        times, values = self._estimator.window()
        now = basis.time
        if now is None or times.size < 8:
            return
        keep = times >= now - self.params.warm_start_window_s
        times, values = times[keep] - now, values[keep]
        active = np.flatnonzero(basis.active)
        if times.size < 2 * active.size + 4:
            return
        omega = 2.0 * math.pi * basis.frequencies_hz()[active]
        columns = [np.ones_like(times), times]
        for w in omega:
            columns += [np.cos(w * times), np.sin(w * times)]
        design = np.stack(columns, axis=1)
        coef, *_ = np.linalg.lstsq(design, values, rcond=None)
        T = self._period_estimate
        p = self.params
        phases = basis.pair_phases()
        for j, slot in enumerate(active):
            if slot not in slots:
                continue
            w = omega[j]
            theta = coef[2 + 2 * j] - 1j * coef[3 + 2 * j]            # per axis, complex, rad
            accel = (-w * w + 1j * p.model_damping * w) * theta
            hold = 1.0 if p.inner_feedforward else (1.0 - np.exp(-1j * w * T)) / (1j * w * T)
            path = np.exp(-1j * w * p.loop_delay_frames * T) * hold / (1.0 + 1j * w * p.model_actuator_lag_s)
            c = accel / path * np.exp(-1j * phases[slot])
            axes = self._slot_axes[slot]
            self.w_hat[:, 1 + 2 * slot] = np.where(axes, c.real / math.sqrt(2.0), 0.0)
            self.w_hat[:, 2 + 2 * slot] = np.where(axes, -c.imag / math.sqrt(2.0), 0.0)
