"""Identification of the AVC's secondary path: excitation, ARX least squares, order and delay selection.

The feedback AVC of section 3.3 needs a model ``s(n)`` of the secondary path, "the dynamic from the control
input u(t) to system response y(t)", identified off line as an IIR filter [19]. Here the path runs from the
joint-angle reference the AVC sends to the inner position loop, sampled at the vision rate, to the pointing
error the camera measures at the same rate. The model is an ARX (equation error) filter

    A(q) y(n) = B(q) u(n − n_k) + ε(n),
    A(q) = 1 + a_1 q⁻¹ + … + a_na q⁻ⁿᵃ,   B(q) = b_0 + b_1 q⁻¹ + … + b_(nb−1) q⁻⁽ⁿᵇ⁻¹⁾,

fitted by linear least squares. The delay ``n_k`` is detected from a least-squares FIR (impulse response)
estimate, the orders ``(na, nb)`` are chosen by an information criterion (AIC, FPE or MDL), and the fit is
graded by the simulation NRMSE fit (%) on held-out data and the whiteness of the one-step residuals. A model
that is unstable or fits badly is refused (:class:`SysIdError`) rather than saved.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike

CRITERIA = ('aic', 'fpe', 'mdl')
MODEL_FORMAT = 'pantilt_control/arx-1'


class SysIdError(ValueError):
    """An identification that cannot be done, or a model that must not be used or saved (with the reason)."""


# -- excitation ---------------------------------------------------------------------------------------

_PRBS_TAPS = {  # maximal-length Fibonacci LFSR feedback taps (1-based bit positions)
    5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7), 11: (11, 9),
    12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4),
}


def prbs(n_samples: int, amplitude: float, *, register_bits: int = 9, hold: int = 1,
         seed: int = 1) -> np.ndarray:
    """A maximum-length pseudo-random binary sequence of ±amplitude.

    Args:
        n_samples: length of the sequence, samples.
        amplitude: level of the two values (the unit of the signal, e.g. rad).
        register_bits: length of the shift register (5–16); the period is ``(2**bits − 1)·hold`` samples.
        hold: samples each bit is held (a clock divider; > 1 moves the power to lower frequencies).
        seed: non-zero initial register state.

    Returns:
        Array of ``n_samples`` values, each +amplitude or −amplitude.

    Raises:
        SysIdError: an argument out of range.
    """
    if register_bits not in _PRBS_TAPS:
        raise SysIdError(f'register_bits: {register_bits} not in {min(_PRBS_TAPS)}..{max(_PRBS_TAPS)}')
    if n_samples < 1 or hold < 1:
        raise SysIdError(f'n_samples and hold must be ≥ 1, got {n_samples}, {hold}')
    if not (amplitude > 0.0 and math.isfinite(amplitude)):
        raise SysIdError(f'amplitude: positive finite value expected, got {amplitude!r}')
    state = (seed % (2**register_bits - 1)) + 1
    taps = _PRBS_TAPS[register_bits]
    n_bits = -(-n_samples // hold)
    bits = np.empty(n_bits)
    for i in range(n_bits):
        bits[i] = state & 1
        feedback = 0
        for tap in taps:
            feedback ^= (state >> (register_bits - tap)) & 1
        state = (state >> 1) | (feedback << (register_bits - 1))
    return amplitude * (2.0 * np.repeat(bits, hold)[:n_samples] - 1.0)


def two_axis_prbs(n_samples: int, amplitude: float, *, hold: int = 1, seed: int = 0) -> np.ndarray:
    """Independent PRBS for the two axes [pan, tilt] (shift registers of 9 and 10 bits), shape (n, 2).

    Args:
        n_samples: length, samples.
        amplitude: level, the signal's unit (rad here).
        hold: samples per bit.
        seed: seed of the registers.
    """
    return np.column_stack([
        prbs(n_samples, amplitude, register_bits=bits, hold=hold, seed=seed + 1 + i)
        for i, bits in enumerate((9, 10))
    ])


def white_noise(n_samples: int, std: float, *, seed: int = 1) -> np.ndarray:
    """Gaussian white noise of standard deviation ``std`` (the unit of the signal)."""
    if n_samples < 1 or not (std > 0.0 and math.isfinite(std)):
        raise SysIdError(f'white_noise: n_samples ≥ 1 and std > 0 expected, got {n_samples}, {std!r}')
    return np.random.default_rng(seed).normal(0.0, std, n_samples)


# -- the model ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ArxModel:
    """A discrete ARX/IIR model ``A(q) y(n) = B(q) u(n − delay)`` of the secondary path ``s(n)``.

    Attributes:
        sample_rate_hz: the rate it was identified at (the vision rate), Hz.
        a: ``(a_1, …, a_na)`` of A(q) (the leading 1 is implicit).
        b: ``(b_0, …, b_(nb−1))`` of B(q), output unit per input unit (rad/rad here).
        delay: input delay n_k, samples.
        fit_percent: NRMSE simulation fit on validation data, % (100 = perfect; nan if unknown).
        whiteness: share of residual autocorrelation lags inside the 99 % band (1.0 = white; nan if unknown).
        created: ISO 8601 UTC date of the identification.
        method: how the data were made and fitted (free text, e.g. the command that regenerates it).
        extra: further information written to the file (criterion table, excitation settings, …).
    """

    sample_rate_hz: float
    a: tuple[float, ...]
    b: tuple[float, ...]
    delay: int
    fit_percent: float = math.nan
    whiteness: float = math.nan
    created: str = ''
    method: str = ''
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        """Validate and normalise the coefficients."""
        a = tuple(float(v) for v in self.a)
        b = tuple(float(v) for v in self.b)
        object.__setattr__(self, 'a', a)
        object.__setattr__(self, 'b', b)
        if not (self.sample_rate_hz > 0.0 and math.isfinite(self.sample_rate_hz)):
            raise SysIdError(f'sample_rate_hz: positive finite value expected, got {self.sample_rate_hz!r}')
        if not b:
            raise SysIdError('b: at least one coefficient expected')
        if not all(math.isfinite(v) for v in a + b):
            raise SysIdError('a, b: non-finite coefficient')
        if not isinstance(self.delay, int) or isinstance(self.delay, bool) or self.delay < 0:
            raise SysIdError(f'delay: a non-negative integer expected, got {self.delay!r}')

    @property
    def poles(self) -> np.ndarray:
        """Roots of z^na·A(z)."""
        if not self.a:
            return np.zeros(0, dtype=complex)
        return np.roots(np.concatenate(([1.0], self.a)))

    @property
    def spectral_radius(self) -> float:
        """Largest pole magnitude (0 for an FIR model)."""
        poles = self.poles
        return float(np.max(np.abs(poles))) if poles.size else 0.0

    def is_stable(self, margin: float = 1e-6) -> bool:
        """All poles strictly inside the unit circle (by ``margin``)."""
        return self.spectral_radius < 1.0 - margin

    @property
    def dc_gain(self) -> float:
        """Steady-state gain B(1)/A(1)."""
        return float(sum(self.b) / (1.0 + sum(self.a)))

    def frequency_response(self, frequency_hz: ArrayLike) -> np.ndarray:
        """Complex response ``z^−delay·B(z)/A(z)`` at ``z = exp(j2πf/f_s)``."""
        f = np.asarray(frequency_hz, dtype=float)
        z1 = np.exp(-2j * np.pi * f / self.sample_rate_hz)
        num = sum(bk * z1 ** (k + self.delay) for k, bk in enumerate(self.b))
        den = 1.0 + sum(ak * z1 ** (k + 1) for k, ak in enumerate(self.a))
        return num / den

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Output of the model for the input sequence ``u`` from rest (zero initial conditions)."""
        filt = SecondaryPathFilter(self)
        return np.array([filt.step(v) for v in np.asarray(u, dtype=float)])

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping of :func:`save_model`."""
        return {
            'format': MODEL_FORMAT,
            'sample_rate_hz': float(self.sample_rate_hz),
            'a': [float(v) for v in self.a],
            'b': [float(v) for v in self.b],
            'delay': int(self.delay),
            'fit_percent': float(self.fit_percent),
            'whiteness': float(self.whiteness),
            'created': self.created,
            'method': self.method,
            **({'extra': _plain(self.extra)} if self.extra else {}),
        }

    @classmethod
    def from_dict(cls, data: Any) -> ArxModel:
        """Build a model from the mapping :meth:`to_dict` writes.

        Raises:
            SysIdError: a key is missing or ill-typed.
        """
        if not isinstance(data, dict):
            raise SysIdError(f'model: a mapping expected, got {type(data).__name__}')
        if data.get('format') != MODEL_FORMAT:
            raise SysIdError(f'format: {MODEL_FORMAT!r} expected, got {data.get("format")!r}')
        try:
            return cls(
                sample_rate_hz=float(data['sample_rate_hz']),
                a=tuple(float(v) for v in data['a'] or ()),
                b=tuple(float(v) for v in data['b']),
                delay=int(data['delay']),
                fit_percent=float(data.get('fit_percent', math.nan)),
                whiteness=float(data.get('whiteness', math.nan)),
                created=str(data.get('created', '')),
                method=str(data.get('method', '')),
                extra=dict(data.get('extra') or {}),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, SysIdError):
                raise
            raise SysIdError(f'model: {exc!r}') from exc


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars/arrays turned into YAML-safe Python types."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


class SecondaryPathFilter:
    """Streaming implementation of an :class:`ArxModel` (eq. 27's ``s(n)`` applied sample by sample).

    Args:
        model: the model to run.
    """

    def __init__(self, model: ArxModel) -> None:
        """Allocate the input and output histories."""
        self.model = model
        self._a = np.asarray(model.a, dtype=float)
        self._b = np.asarray(model.b, dtype=float)
        self._u = np.zeros(model.delay + len(model.b))
        self._y = np.zeros(len(model.a))

    def reset(self) -> None:
        """Zero the histories (rest)."""
        self._u[:] = 0.0
        self._y[:] = 0.0

    def step(self, u: float) -> float:
        """Push one input sample and return the output at the same instant."""
        self._u = np.roll(self._u, 1)
        self._u[0] = u
        y = float(self._b @ self._u[self.model.delay:])
        if self._y.size:
            y -= float(self._a @ self._y)
            self._y = np.roll(self._y, 1)
            self._y[0] = y
        return y


# -- fitting ------------------------------------------------------------------------------------------

def _regressors(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int) -> tuple[np.ndarray, np.ndarray]:
    start = max(na, nk + nb - 1)
    rows = np.arange(start, len(y))
    cols = [-y[rows - i] for i in range(1, na + 1)] + [u[rows - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[rows]


def fit_arx(u: ArrayLike, y: ArrayLike, na: int, nb: int, delay: int, sample_rate_hz: float) -> tuple[
        ArxModel, float, int]:
    """Least-squares ARX fit of fixed orders.

    Args:
        u: input sequence (rad).
        y: output sequence (rad), same length.
        na: order of A (≥ 0).
        nb: number of B coefficients (≥ 1).
        delay: input delay n_k, samples (≥ 0).
        sample_rate_hz: sampling rate of the data, Hz.

    Returns:
        The model, the mean squared one-step residual (rad²) and the number of equations used.

    Raises:
        SysIdError: too few samples for the orders.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise SysIdError(f'u, y: equal-length 1-D sequences expected, got {u.shape}, {y.shape}')
    if na < 0 or nb < 1 or delay < 0:
        raise SysIdError(f'orders: na ≥ 0, nb ≥ 1, delay ≥ 0 expected, got {na}, {nb}, {delay}')
    phi, target = _regressors(u, y, na, nb, delay)
    if phi.shape[0] < 4 * phi.shape[1] + 10:
        raise SysIdError(f'too few samples ({len(y)}) for na={na}, nb={nb}, delay={delay}')
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    residual = target - phi @ theta
    model = ArxModel(sample_rate_hz=sample_rate_hz, a=tuple(theta[:na]), b=tuple(theta[na:]), delay=delay)
    return model, float(np.mean(residual**2)), phi.shape[0]


def detect_delay(u: ArrayLike, y: ArrayLike, *, max_delay: int = 10, na: int = 2, nb: int = 2) -> int:
    """Input delay: the n_k whose ARX(na, nb, n_k) least-squares fit leaves the smallest residual.

    A model with too large a delay cannot explain the first part of the response, one with too small a delay
    spends its nb coefficients on the dead time; the loss is smallest at the true delay (the method of
    MATLAB's ``delayest``).

    Args:
        u: input sequence.
        y: output sequence.
        max_delay: largest delay considered, samples.
        na: A order of the test models.
        nb: B length of the test models.

    Returns:
        The delay n_k in samples.

    Raises:
        SysIdError: the output does not respond to the input (no fit explains more than 10 % of its power).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    losses = []
    for nk in range(max_delay + 1):
        _, loss, _ = fit_arx(u, y, na, nb, nk, 1.0)
        losses.append(loss)
    best = int(np.argmin(losses))
    # the output's own past explains a smooth signal well: compare with the fit that has no input at all
    phi, target = _regressors(u, y, na, 1, best)
    theta, *_ = np.linalg.lstsq(phi[:, :na], target, rcond=None)
    loss_no_input = float(np.mean((target - phi[:, :na] @ theta) ** 2)) if na else float(np.mean(target**2))
    if losses[best] > 0.9 * loss_no_input:
        raise SysIdError(f'no response of the output to the input within {max_delay} samples')
    return best


def information_criterion(loss: float, n_parameters: int, n_equations: int, criterion: str) -> float:
    """AIC, FPE or MDL of a least-squares fit (smaller is better).

    Args:
        loss: mean squared residual.
        n_parameters: number of estimated parameters d.
        n_equations: number of equations N.
        criterion: 'aic' (N·ln V + 2d), 'fpe' (V·(N+d)/(N−d)) or 'mdl' (N·ln V + d·ln N).
    """
    v = max(loss, 1e-300)
    n, d = n_equations, n_parameters
    if criterion == 'aic':
        return n * math.log(v) + 2 * d
    if criterion == 'fpe':
        return v * (n + d) / max(n - d, 1)
    if criterion == 'mdl':
        return n * math.log(v) + d * math.log(n)
    raise SysIdError(f'criterion: one of {CRITERIA} expected, got {criterion!r}')


def nrmse_fit_percent(y: ArrayLike, y_model: ArrayLike) -> float:
    """Normalised root-mean-square fit ``100·(1 − ‖y − ŷ‖/‖y − mean(y)‖)``, % (100 = perfect)."""
    y = np.asarray(y, dtype=float)
    y_model = np.asarray(y_model, dtype=float)
    spread = float(np.linalg.norm(y - np.mean(y)))
    if spread == 0.0:
        return -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_model)) / spread)


def residual_whiteness(residual: ArrayLike, max_lag: int = 20) -> float:
    """Share of normalised autocorrelation lags 1..max_lag inside the 99 % band ±2.58/√N (1.0 = white)."""
    e = np.asarray(residual, dtype=float)
    e = e - np.mean(e)
    n = e.size
    r0 = float(e @ e)
    if n <= max_lag or r0 == 0.0:
        return math.nan
    lags = np.array([float(e[k:] @ e[:-k]) / r0 for k in range(1, max_lag + 1)])
    return float(np.mean(np.abs(lags) <= 2.58 / math.sqrt(n)))


@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of :func:`identify`.

    Attributes:
        model: the selected model (with fit and whiteness filled in).
        criterion: the criterion used.
        candidates: per (na, nb): criterion value on the estimation data.
        validation_fit_percent: NRMSE simulation fit on the validation data, %.
        estimation_fit_percent: the same on the estimation data, %.
        whiteness: residual whiteness of the one-step residuals on the validation data.
    """

    model: ArxModel
    criterion: str
    candidates: dict[tuple[int, int], float]
    validation_fit_percent: float
    estimation_fit_percent: float
    whiteness: float

    def report(self) -> str:
        """A human-readable summary."""
        m = self.model
        lines = [
            f'ARX model at {m.sample_rate_hz:g} Hz: na={len(m.a)}, nb={len(m.b)}, delay={m.delay} samples '
            f'(orders by {self.criterion.upper()})',
            f'  a = {list(np.round(m.a, 6))}',
            f'  b = {list(np.round(m.b, 6))}',
            f'  fit (NRMSE, simulation) estimation {self.estimation_fit_percent:.2f} %, '
            f'validation {self.validation_fit_percent:.2f} %; residual whiteness {self.whiteness:.2f}',
            f'  stable: {m.is_stable()} (spectral radius {m.spectral_radius:.4f}); DC gain {m.dc_gain:.4f}',
        ]
        return '\n'.join(lines)


def identify(u: ArrayLike, y: ArrayLike, sample_rate_hz: float, *, na_max: int = 4, nb_max: int = 4,
             delay: int | None = None, max_delay: int = 10, criterion: str = 'mdl',
             validation_share: float = 0.3, method: str = '') -> IdentificationResult:
    """Fit the secondary path: detect the delay, choose the orders by a criterion, grade the fit.

    Args:
        u: excitation applied (rad), one sample per vision frame.
        y: measured response (rad), same length.
        sample_rate_hz: the vision rate, Hz.
        na_max: largest order of A tried (0..na_max).
        nb_max: largest number of B coefficients tried (1..nb_max).
        delay: the delay n_k if known; None detects it (:func:`detect_delay`).
        max_delay: largest delay considered by the detection, samples.
        criterion: 'aic', 'fpe' or 'mdl' (default: MDL, consistent: it does not over-fit as the data grow).
        validation_share: trailing share of the data kept out of the fit for validation.
        method: text recorded in the model (how the data were made).

    Returns:
        The result; the model is not checked here (see :func:`check_model`).

    Raises:
        SysIdError: bad arguments or data.
    """
    if criterion not in CRITERIA:
        raise SysIdError(f'criterion: one of {CRITERIA} expected, got {criterion!r}')
    if not 0.1 <= validation_share <= 0.5:
        raise SysIdError(f'validation_share: 0.1..0.5 expected, got {validation_share!r}')
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise SysIdError(f'u, y: equal-length 1-D sequences expected, got {u.shape}, {y.shape}')
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise SysIdError('u, y: non-finite samples (remove lost frames before identifying)')
    y = y - np.mean(y)
    u = u - np.mean(u)
    split = int(len(y) * (1.0 - validation_share))
    u_est, y_est, u_val, y_val = u[:split], y[:split], u[split:], y[split:]
    nk = detect_delay(u_est, y_est, max_delay=max_delay) if delay is None else int(delay)
    candidates: dict[tuple[int, int], float] = {}
    best: tuple[float, ArxModel] | None = None
    for na in range(na_max + 1):
        for nb in range(1, nb_max + 1):
            try:
                model, loss, n_eq = fit_arx(u_est, y_est, na, nb, nk, sample_rate_hz)
            except SysIdError:
                continue
            value = information_criterion(loss, na + nb, n_eq, criterion)
            candidates[(na, nb)] = value
            if best is None or value < best[0]:
                best = (value, model)
    if best is None:
        raise SysIdError(f'no model could be fitted ({len(y)} samples)')
    model = best[1]
    # simulate over the whole record so the validation part starts from the true state, not from rest
    val_fit = nrmse_fit_percent(y_val, model.simulate(u)[split:])
    est_fit = nrmse_fit_percent(y_est, model.simulate(u_est))
    phi, target = _regressors(u_val, y_val, len(model.a), len(model.b), model.delay)
    theta = np.concatenate((model.a, model.b))
    whiteness = residual_whiteness(target - phi @ theta)
    final = ArxModel(
        sample_rate_hz=sample_rate_hz, a=model.a, b=model.b, delay=model.delay, fit_percent=val_fit,
        whiteness=whiteness, created=_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%dT%H:%M:%SZ'),
        method=method,
        extra={'criterion': criterion, 'samples': len(y), 'estimation_fit_percent': round(est_fit, 3)},
    )
    return IdentificationResult(final, criterion, candidates, val_fit, est_fit, whiteness)


# -- checks and files ---------------------------------------------------------------------------------

def check_model(model: ArxModel, *, min_fit_percent: float = 80.0, min_whiteness: float = 0.0) -> None:
    """Refuse a model that must not drive the AVC.

    Args:
        model: the model.
        min_fit_percent: smallest acceptable validation NRMSE fit, %.
        min_whiteness: smallest acceptable residual whiteness (0..1).

    Raises:
        SysIdError: unstable, fit unknown or below ``min_fit_percent``, residuals not white enough,
            or zero gain.
    """
    if not model.is_stable():
        raise SysIdError(
            f'model unstable: spectral radius {model.spectral_radius:.4f} ≥ 1 '
            f'(poles {np.round(model.poles, 4)})')
    if not math.isfinite(model.fit_percent):
        raise SysIdError('model fit unknown: only identified models can be saved')
    if model.fit_percent < min_fit_percent:
        raise SysIdError(
            f'model fits badly: validation fit {model.fit_percent:.1f} % < {min_fit_percent:g} %')
    if math.isfinite(model.whiteness) and model.whiteness < min_whiteness:
        raise SysIdError(f'model residuals not white: {model.whiteness:.2f} < {min_whiteness:g}')
    if abs(sum(model.b)) < 1e-9 and not np.any(np.abs(model.b) > 1e-9):
        raise SysIdError('model has zero gain')


AXIS_NAMES = ('pan', 'tilt')
FILE_FORMAT = 'pantilt_control/secondary-path-1'


def save_secondary_path(path: str | Path, models: Sequence[ArxModel], *, header: str = '',
                        overwrite: bool = False, min_fit_percent: float = 80.0) -> Path:
    """Write the checked models of both axes [pan, tilt] to one YAML file.

    Args:
        path: output file.
        models: the two models (each checked with :func:`check_model` first), same sample rate.
        header: comment lines written at the top (e.g. the command that regenerates the file).
        overwrite: replace an existing file (refused otherwise).
        min_fit_percent: passed to :func:`check_model`.

    Returns:
        The path written.

    Raises:
        SysIdError: a model is refused (the reason names the axis), or the file exists and ``overwrite``
            is false.
    """
    models = tuple(models)
    if len(models) != len(AXIS_NAMES):
        raise SysIdError(f'models: one per axis {AXIS_NAMES} expected, got {len(models)}')
    for name, model in zip(AXIS_NAMES, models):
        try:
            check_model(model, min_fit_percent=min_fit_percent)
        except SysIdError as exc:
            raise SysIdError(f'{name}: {exc}') from exc
    if len({m.sample_rate_hz for m in models}) != 1:
        raise SysIdError('models: the axes were identified at different rates')
    path = Path(path)
    if path.exists() and not overwrite:
        raise SysIdError(f'{path} exists: refusing to overwrite (pass overwrite/--force)')
    data = {
        'format': FILE_FORMAT,
        'sample_rate_hz': float(models[0].sample_rate_hz),
        'axes': {name: m.to_dict() for name, m in zip(AXIS_NAMES, models)},
    }
    comment = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(comment + yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding='utf-8')
    return path


def load_secondary_path(path: str | Path, *, sample_rate_hz: float | None = None,
                        rate_tolerance: float = 0.02,
                        min_fit_percent: float = 0.0) -> tuple[ArxModel, ArxModel]:
    """Read the models [pan, tilt] written by :func:`save_secondary_path` and check them.

    Args:
        path: the YAML file.
        sample_rate_hz: if given, the rate the models must have been identified at (the frame rate), Hz.
        rate_tolerance: relative tolerance on that rate.
        min_fit_percent: refuse a model whose recorded fit is below this, %.

    Returns:
        The two models.

    Raises:
        SysIdError: missing or malformed file, unstable model, or a rate that does not match.
    """
    path = Path(path)
    if not path.is_file():
        raise SysIdError(f'model file {str(path)!r} does not exist')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise SysIdError(f'model file {path}: not YAML ({exc})') from exc
    if not isinstance(data, dict) or data.get('format') != FILE_FORMAT:
        raise SysIdError(f'model file {path}: format {FILE_FORMAT!r} expected')
    axes = data.get('axes')
    if not isinstance(axes, dict) or set(axes) != set(AXIS_NAMES):
        raise SysIdError(f'model file {path}: axes {AXIS_NAMES} expected')
    models = []
    for name in AXIS_NAMES:
        try:
            model = ArxModel.from_dict(axes[name])
        except SysIdError as exc:
            raise SysIdError(f'model file {path}, {name}: {exc}') from exc
        if not model.is_stable():
            raise SysIdError(
                f'model file {path}, {name}: unstable model (spectral radius {model.spectral_radius:.4f})')
        if math.isfinite(model.fit_percent) and model.fit_percent < min_fit_percent:
            raise SysIdError(
                f'model file {path}, {name}: fit {model.fit_percent:.1f} % < {min_fit_percent:g} %')
        off_rate = sample_rate_hz is not None and (
            abs(model.sample_rate_hz - sample_rate_hz) > rate_tolerance * sample_rate_hz)
        if off_rate:
            raise SysIdError(
                f'model file {path} was identified at {model.sample_rate_hz:g} Hz but the frame rate is '
                f'{sample_rate_hz:g} Hz: identify the secondary path at this rate')
        models.append(model)
    return models[0], models[1]


def arx_from_sequences(a: Sequence[float], b: Sequence[float], delay: int, sample_rate_hz: float) -> ArxModel:
    """Convenience constructor of a model with known coefficients (tests, hand-made models)."""
    return ArxModel(sample_rate_hz=sample_rate_hz, a=tuple(a), b=tuple(b), delay=delay)
