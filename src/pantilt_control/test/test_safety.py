"""Controller-node helpers: vision-sample classification, joint-state buffer, staleness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pantilt_control.safety import InputCheck, JointStateBuffer, classify_angles, is_stale


@pytest.mark.parametrize(('x', 'y', 'verdict'), [
    (0.0, 0.0, InputCheck.VALID),
    (0.01, -0.2, InputCheck.VALID),
    (math.nan, math.nan, InputCheck.LOST),
    (math.nan, 0.0, InputCheck.MALFORMED),
    (0.0, math.nan, InputCheck.MALFORMED),
    (math.inf, 0.0, InputCheck.MALFORMED),
    (-math.inf, -math.inf, InputCheck.MALFORMED),
])
def test_classify_angles(x: float, y: float, verdict: InputCheck) -> None:
    assert classify_angles(x, y) is verdict


def test_buffer_interpolates_and_bounds_extrapolation() -> None:
    buf = JointStateBuffer(horizon_s=1.0)
    assert buf.angle_at(0.0) is None
    for i in range(11):
        assert buf.add(i * 0.01, np.array([i * 0.001, -i * 0.001]), np.zeros(2))
    np.testing.assert_allclose(buf.angle_at(0.055), [0.0055, -0.0055])
    np.testing.assert_allclose(buf.angle_at(0.1), [0.01, -0.01])
    np.testing.assert_allclose(buf.angle_at(0.12), [0.01, -0.01])       # nearest, within 50 ms
    assert buf.angle_at(0.2) is None                                     # too far ahead
    assert not buf.add(0.05, np.zeros(2), np.zeros(2))                   # out of order refused
    assert len(buf) == 11


def test_buffer_forgets_old_samples() -> None:
    buf = JointStateBuffer(horizon_s=0.5)
    for i in range(200):
        buf.add(i * 0.01, np.zeros(2), np.zeros(2))
    assert len(buf) == 51
    assert buf.latest is not None and buf.latest.t == pytest.approx(1.99)


def test_staleness() -> None:
    assert is_stale(None, 1.0, 0.5)
    assert not is_stale(0.8, 1.0, 0.5)
    assert is_stale(0.4, 1.0, 0.5)
    with pytest.raises(ValueError, match='horizon_s'):
        JointStateBuffer(0.0)
