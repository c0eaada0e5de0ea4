import math

import numpy as np
import pytest

from pantilt_hw.plant import PanTiltPlant, RigParameters
from pantilt_hw.rigs import RIGS
from pantilt_hw.torque_dither import TorqueDither, TorqueGrid

GRID = TorqueGrid(lsb_nm=(0.01, 0.02), code_min=(-100, -100), code_max=(100, 100))


def test_writes_are_codes_that_average_to_the_command_also_with_writes_between_cycles():
    dither = TorqueDither(GRID, (1.0, 1.0))
    wanted = np.array([0.123, -0.0555])
    times, outputs = [], []
    t = 0.0
    for k in range(400):
        t += 0.005
        times.append(t)
        outputs.append(dither.output(t, wanted, periodic=True))
        if k % 3 == 0:                       # a command arriving between two cycles, written at once
            times.append(t + 0.0013)
            outputs.append(dither.output(t + 0.0013, wanted, periodic=False))
    outputs = np.asarray(outputs)
    codes = outputs / np.asarray(GRID.lsb_nm)
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    spans = np.diff(np.r_[times, t + 0.005])
    mean = (outputs * spans[:, None]).sum(axis=0) / spans.sum()
    assert np.all(np.abs(mean - wanted) <= [1e-4, 2e-4])               # 1 % of a code
    assert abs(round(wanted[0] / 0.01) * 0.01 - wanted[0]) > 2e-3      # the nearest code alone: 0.12


def test_never_beyond_the_torque_limit_and_exact_zero_for_zero():
    dither = TorqueDither(GRID, (0.055, 0.055))
    outs = np.array([dither.output(0.005 * k, [0.0549, -0.06], periodic=True) for k in range(1, 200)])
    assert outs[:, 0].max() <= 0.055 and outs[:, 1].min() >= -0.055
    assert dither.output(1.0, [0.0, 0.0], periodic=True).tolist() == [0.0, 0.0]
    assert dither.output(1.005, [0.0, 0.0], periodic=True).tolist() == [0.0, 0.0]
    dither.set_limit((0.02, 0.02))
    outs = [dither.output(1.01 + 0.005 * k, [0.5, 0.5], periodic=True) for k in range(10)]
    assert max(np.max(np.abs(o)) for o in outs) <= 0.02


def test_the_plant_names_its_grid():
    servo = PanTiltPlant(RIGS['dynamixel-xm430']).torque_grid
    assert servo is not None and servo.code_max == (1193, 1193) and servo.code_min == (-1193, -1193)
    assert servo.lsb_nm[0] == pytest.approx(1.783 * 2.69e-3, rel=1e-3)
    dac = PanTiltPlant(RigParameters()).torque_grid
    assert dac is not None and dac.code_min == (-2048, -2048) and dac.code_max == (2047, 2047)
    assert PanTiltPlant(RigParameters(dac_bits=0)).torque_grid is None


@pytest.mark.parametrize('kwargs', [dict(lsb_nm=(0.0, 0.1)), dict(lsb_nm=(math.inf, 0.1)),
                                    dict(code_min=(1, 0)), dict(code_max=(-1, 5))])
def test_a_grid_that_is_not_one_is_refused(kwargs):
    fields = dict(lsb_nm=(0.1, 0.1), code_min=(-1, -1), code_max=(1, 1)) | kwargs
    with pytest.raises(ValueError):
        TorqueGrid(**fields)


def test_a_minimum_hold_changes_codes_less_often_and_still_averages_to_the_command():
    dither = TorqueDither(GRID, (1.0, 1.0), min_hold_s=0.02)
    t, times, outs = 0.0, [], []
    for k in range(800):
        t += 0.005
        wanted = [0.1234 + 0.002 * math.sin(k / 50.0), 0.0]        # a command that moves under the hold
        times.append(t)
        outs.append(dither.output(t, wanted, periodic=True))
    outs = np.asarray(outs)
    changes = np.flatnonzero(np.diff(outs[:, 0]) != 0.0)
    assert np.diff(times)[0] * np.diff(changes).min() >= 0.02 - 1e-9    # never two changes within 20 ms
    commanded = 0.1234 + 0.002 * np.sin(np.arange(800) / 50.0)
    assert abs(outs[:, 0].mean() - commanded.mean()) < 2e-4               # 2 % of a code
    with pytest.raises(ValueError, match='min_hold_s'):
        TorqueDither(GRID, (1.0, 1.0), min_hold_s=-1.0)


def _effective_mean(delay_up_s: float, tell: bool) -> np.ndarray:
    """Mean torque the servos held when each raised code leaves ``delay_up_s`` after its decision."""
    dither = TorqueDither(GRID, (1.0, 1.0))
    wanted = np.array([0.123, -0.0555])
    starts, codes = [], []
    before = np.zeros(2)
    for k in range(1, 2001):
        t = 0.005 * k
        out = dither.output(t, wanted, periodic=True)
        delay = np.where(out > before, delay_up_s, 0.0)       # only a rise is late (one delay per write)
        late = float(delay.max())
        if tell:
            dither.written(late)
        starts.append(t + late)
        codes.append(out)
        before = out
    starts, codes = np.asarray(starts), np.asarray(codes)
    spans = np.diff(np.r_[starts, 0.005 * 2001])
    return (codes * spans[:, None]).sum(axis=0) / spans.sum() - wanted


def test_a_write_that_leaves_late_is_paid_back_once_the_loop_says_how_late():
    # The servos hold the code before until the bytes leave. A delay that falls on the rises alone (a
    # thread preempted only then) biases the torque low unless the dither is told (written()).
    untold = _effective_mean(0.0015, tell=False)
    told = _effective_mean(0.0015, tell=True)
    assert np.all(np.abs(untold) > [5e-4, 5e-4])                     # 2.5-5 % of a code off
    assert np.all(np.abs(told) <= [1e-4, 2e-4])                      # 1 % of a code


def test_an_axis_wanted_zero_owes_nothing_for_a_late_write():
    dither = TorqueDither(GRID, (1.0, 1.0))
    dither.output(0.005, [0.123, 0.0], periodic=True)
    dither.written(0.004)
    out = [dither.output(0.005 * k, [0.123, 0.0], periodic=True) for k in range(2, 50)]
    assert all(o[1] == 0.0 for o in out)
    dither.written(float('nan'))                                     # nothing known: nothing owed
    dither.written(-1.0)


@pytest.mark.parametrize('hold', [-0.001, math.inf, math.nan, 0.1001])
def test_a_hold_outside_zero_to_the_maximum_is_refused(hold):
    with pytest.raises(ValueError, match=r'min_hold_s: a duration in \[0, 0.1\] s expected'):
        TorqueDither(GRID, (1.0, 1.0), hold)
