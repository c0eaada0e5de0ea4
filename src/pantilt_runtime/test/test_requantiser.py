import numpy as np
import pytest
from pantilt_runtime.requantiser import ErrorFeedbackRequantiser, RequantiserError


def held_mean(times, outputs, end):
    """Time-weighted mean of outputs held from each time to the next (the last until ``end``)."""
    spans = np.diff(np.r_[times, end])
    return (np.asarray(outputs) * spans[:, None]).sum(axis=0) / spans.sum()


def test_the_codes_average_to_the_wanted_torque_over_irregular_holds():
    q = ErrorFeedbackRequantiser([0.01, 0.001], [-100, -100], [100, 100])
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.002, 0.008, 2000))
    wanted = np.array([0.0234, -0.0417])
    outputs = [q.step(t, wanted, wanted, periodic=True) for t in times]
    codes = np.asarray(outputs)[:, 0] / 0.01
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)                  # on the grid
    assert set(np.round(codes).astype(int)) <= {1, 2, 3, 4}                          # near 2.34
    mean = held_mean(times, outputs, times[-1] + 0.005)
    assert np.all(np.abs(mean - wanted) <= [2e-5, 2e-6])
    assert abs(q.quantise(wanted)[0] - wanted[0]) > 3e-3      # plain rounding: 0.02, 17 % of a code off


def test_zero_outputs_zero_and_forgets_the_error_on_those_axes():
    q = ErrorFeedbackRequantiser([0.01, 0.01], [-10, -10], [10, 10])
    for t in np.arange(1, 20) * 0.005:
        q.step(t, [0.0137, 0.0137], [0.0137, 0.0137], periodic=True)
    q.zero([True, False])
    out = q.step(0.1, [0.0, 0.0137], [0.0, 0.0137], periodic=True)
    assert out[0] == 0.0 and out[1] != 0.0


def test_in_saturation_the_error_is_dropped_not_wound_up():
    q = ErrorFeedbackRequantiser([0.01], [-5], [5])
    t = 0.0
    for _ in range(200):                                           # 1 s wanting 1.0, at most 0.05 out
        t += 0.005
        out = q.step(t, [1.0], [1.0], periodic=True)
    assert out[0] == pytest.approx(0.05)
    outs = []
    for k in range(20):
        t += 0.005
        outs.append(q.step(t, [1.0] if k == 0 else [0.02], [0.02], periodic=True)[0])
    # wound up, 0.95 N·m·s would be owed: 19 s at the top code before coming back to 0.02
    assert np.mean(outs[2:]) == pytest.approx(0.02, abs=0.003)


@pytest.mark.parametrize('lsb, lo, hi', [([0.0], [-1], [1]), ([np.nan], [-1], [1]), ([0.1], [1], [2]),
                                         ([0.1], [-1], [-1])])
def test_a_grid_that_is_not_one_is_refused(lsb, lo, hi):
    with pytest.raises(RequantiserError):
        ErrorFeedbackRequantiser(lsb, lo, hi)
