"""Secondary-path identification: excitation, ARX recovery (orders and delay), refusals, files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from pantilt_control.sysid import (
    ArxModel,
    SysIdError,
    check_model,
    detect_delay,
    fit_arx,
    identify,
    information_criterion,
    load_secondary_path,
    nrmse_fit_percent,
    prbs,
    residual_whiteness,
    save_secondary_path,
    two_axis_prbs,
)

TRUE = ArxModel(sample_rate_hz=10.0, a=(-0.6, 0.2), b=(0.5, 0.3), delay=2)


def _data(model: ArxModel, n: int = 2000, noise: float = 1e-4,
          seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Data of the ARX model itself: A(q)·y = B(q)·u(n − nk) + white equation error."""
    u = prbs(n, 0.01, register_bits=10, seed=seed)
    a = np.concatenate(([1.0], model.a))
    y = model.simulate(u) + lfilter([1.0], a, np.random.default_rng(seed).normal(0.0, noise, n))
    return u, y


def test_prbs_is_binary_balanced_and_periodic() -> None:
    seq = prbs(2 * 511, 0.5, register_bits=9)
    assert set(np.unique(seq)) == {-0.5, 0.5}
    period = seq[:511]
    assert abs(np.sum(period > 0) - 256) == 0  # an m-sequence has 2^(n−1) ones per period
    np.testing.assert_array_equal(seq[511:], period)
    held = prbs(30, 1.0, hold=3)
    assert np.all(held[0::3] == held[1::3]) and np.all(held[1::3] == held[2::3])


def test_two_axis_prbs_is_nearly_uncorrelated() -> None:
    x = two_axis_prbs(3000, 1.0)
    assert x.shape == (3000, 2)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.05


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'register_bits': 4}, 'register_bits'),
    ({'hold': 0}, 'hold'),
    ({'amplitude': 0.0}, 'amplitude'),
    ({'amplitude': math.nan}, 'amplitude'),
])
def test_prbs_refuses_bad_arguments(kwargs: dict, match: str) -> None:
    args = {'n_samples': 10, 'amplitude': 1.0, **kwargs}
    with pytest.raises(SysIdError, match=match):
        prbs(**args)


def test_fit_arx_recovers_coefficients_of_known_orders() -> None:
    u, y = _data(TRUE)
    model, loss, _ = fit_arx(u, y, 2, 2, 2, 10.0)
    np.testing.assert_allclose(model.a, TRUE.a, atol=0.02)
    np.testing.assert_allclose(model.b, TRUE.b, atol=0.02)
    assert loss == pytest.approx(1e-8, rel=0.3)


@pytest.mark.parametrize('delay', [1, 2, 3, 5])
def test_detect_delay_finds_the_dead_time(delay: int) -> None:
    model = ArxModel(10.0, a=(-0.5,), b=(0.4, 0.2), delay=delay)
    u, y = _data(model)
    assert detect_delay(u, y) == delay


def test_detect_delay_refuses_an_output_that_ignores_the_input() -> None:
    u = prbs(1000, 0.01)
    y = np.random.default_rng(0).normal(0.0, 1e-3, 1000)
    with pytest.raises(SysIdError, match='no response'):
        detect_delay(u, y)


@pytest.mark.parametrize('seed', range(5))
def test_identify_recovers_orders_and_delay(seed: int) -> None:
    u, y = _data(TRUE, seed=seed)
    result = identify(u, y, 10.0)   # MDL, the consistent criterion, is the default
    m = result.model
    assert (len(m.a), len(m.b), m.delay) == (2, 2, 2)
    np.testing.assert_allclose(m.a, TRUE.a, atol=0.03)
    np.testing.assert_allclose(m.b, TRUE.b, atol=0.03)
    assert result.validation_fit_percent > 97.0
    assert result.whiteness >= 0.9
    check_model(m)
    assert 'na=2, nb=2, delay=2' in result.report()


@pytest.mark.parametrize('criterion', ['aic', 'fpe'])
def test_aic_and_fpe_find_the_delay_and_at_least_the_true_orders(criterion: str) -> None:
    for seed in range(5):
        m = identify(*_data(TRUE, seed=seed), 10.0, criterion=criterion).model
        assert m.delay == 2
        assert 2 <= len(m.a) <= 3 and 2 <= len(m.b) <= 4   # AIC/FPE may over-fit by a term, never under-fit


def test_information_criteria_penalise_parameters() -> None:
    for name in ('aic', 'fpe', 'mdl'):
        assert information_criterion(1e-4, 10, 500, name) > information_criterion(1e-4, 2, 500, name)
    with pytest.raises(SysIdError, match='criterion'):
        information_criterion(1.0, 1, 10, 'bic')


def test_fit_quality_measures() -> None:
    y = np.sin(np.linspace(0, 20, 400))
    assert nrmse_fit_percent(y, y) == pytest.approx(100.0)
    expected = 100.0 * (1 - np.linalg.norm(y) / np.linalg.norm(y - y.mean()))
    assert nrmse_fit_percent(y, np.zeros_like(y)) == pytest.approx(expected)
    white = np.random.default_rng(1).normal(size=4000)
    coloured = lfilter([1.0], [1.0, -0.9], white)
    assert residual_whiteness(white) >= 0.9
    assert residual_whiteness(coloured) <= 0.3


def test_unstable_model_is_refused() -> None:
    unstable = ArxModel(10.0, a=(-1.2,), b=(0.5,), delay=1, fit_percent=99.0)
    assert not unstable.is_stable()
    with pytest.raises(SysIdError, match='unstable'):
        check_model(unstable)


def test_bad_fit_is_refused_with_the_numbers() -> None:
    u, _ = _data(TRUE)
    y = TRUE.simulate(u) + np.random.default_rng(0).normal(0.0, 0.03, u.size)   # noise ≫ response
    result = identify(u, y, 10.0, delay=2)
    with pytest.raises(SysIdError, match=r'fits badly: validation fit .* < 80 %'):
        check_model(result.model)


def test_save_and_load_round_trip(tmp_path) -> None:
    u, y = _data(TRUE)
    model = identify(u, y, 10.0).model
    path = save_secondary_path(tmp_path / 'm.yaml', [model, model], header='made by: a test')
    assert path.read_text().startswith('# made by: a test\n')
    pan, tilt = load_secondary_path(path, sample_rate_hz=10.0)
    assert pan == model and tilt == model
    with pytest.raises(SysIdError, match='refusing to overwrite'):
        save_secondary_path(path, [model, model])
    save_secondary_path(path, [model, model], overwrite=True)


def test_save_refuses_unstable_or_unfitted_models(tmp_path) -> None:
    unstable = ArxModel(10.0, a=(-1.2,), b=(0.5,), delay=1, fit_percent=99.0)
    good = ArxModel(10.0, a=(-0.5,), b=(0.5,), delay=1, fit_percent=99.0)
    with pytest.raises(SysIdError, match='tilt: model unstable'):
        save_secondary_path(tmp_path / 'x.yaml', [good, unstable])
    with pytest.raises(SysIdError, match='fit unknown'):
        save_secondary_path(tmp_path / 'x.yaml', [good, ArxModel(10.0, a=(), b=(1.0,), delay=1)])
    assert not (tmp_path / 'x.yaml').exists()


@pytest.mark.parametrize(('content', 'match'), [
    (None, 'does not exist'),
    ('[1, 2', 'not YAML'),
    ('format: other\n', 'format'),
    ('format: pantilt_control/secondary-path-1\naxes: {pan: {}}\n', 'axes'),
])
def test_load_refuses_missing_or_malformed_files(tmp_path, content, match) -> None:
    path = tmp_path / 'm.yaml'
    if content is not None:
        path.write_text(content)
    with pytest.raises(SysIdError, match=match):
        load_secondary_path(path)


def test_load_refuses_a_model_of_another_rate(tmp_path) -> None:
    good = ArxModel(10.0, a=(-0.5,), b=(0.5,), delay=1, fit_percent=99.0)
    path = save_secondary_path(tmp_path / 'm.yaml', [good, good])
    with pytest.raises(SysIdError, match='identified at 10 Hz but the frame rate is 30 Hz'):
        load_secondary_path(path, sample_rate_hz=30.0)


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'sample_rate_hz': 0.0}, 'sample_rate_hz'),
    ({'b': ()}, 'b'),
    ({'a': (math.inf,)}, 'non-finite'),
    ({'delay': -1}, 'delay'),
])
def test_model_validation(kwargs: dict, match: str) -> None:
    args = {'sample_rate_hz': 10.0, 'a': (0.1,), 'b': (1.0,), 'delay': 1, **kwargs}
    with pytest.raises(SysIdError, match=match):
        ArxModel(**args)


def test_frequency_response_matches_simulation_gain() -> None:
    f = 0.5
    n = np.arange(2000)
    u = np.sin(2 * np.pi * f * n / 10.0)
    y = TRUE.simulate(u)
    h = TRUE.frequency_response(f)
    expected = np.abs(h) * np.sin(2 * np.pi * f * n / 10.0 + np.angle(h))
    np.testing.assert_allclose(y[500:], expected[500:], atol=1e-9)
    assert TRUE.dc_gain == pytest.approx(0.8 / 0.6)
