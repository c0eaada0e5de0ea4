"""Stewart platform kinematics: hand-computed poses, FK round trip, Jacobian, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_disturbance.kinematics import (
    LEG_NAMES,
    StewartGeometry,
    StewartPlatform,
    WorkspaceError,
    check_motion,
    rotation_matrix,
)
from stewart_disturbance.waveforms import BaseMotion

G = StewartGeometry()
RB, RP, H = G.base_radius, G.top_radius, G.home_height
# Angle at the base centre between a leg's base joint and its top joint, at home: 60° − α_b − α_p.
DELTA = math.radians(60.0) - G.base_half_angle - G.top_half_angle


def pose(**kw: float) -> np.ndarray:
    p = np.zeros(6)
    for i, k in enumerate(('x', 'y', 'z', 'roll', 'pitch', 'yaw')):
        p[i] = kw.get(k, 0.0)
    return p


@pytest.fixture
def platform() -> StewartPlatform:
    return StewartPlatform()


def test_home_legs_are_equal_and_match_the_law_of_cosines(platform):
    L = platform.leg_lengths(np.zeros(6))
    expected = math.sqrt(RB**2 + RP**2 - 2 * RB * RP * math.cos(DELTA) + H**2)
    np.testing.assert_allclose(L, expected, rtol=1e-14)
    assert expected == pytest.approx(0.400718, abs=1e-6)     # 0.3 m, 0.2 m, 40°, 0.35 m worked by hand
    assert platform.home_leg_length == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize('yaw_deg', [-10.0, -2.0, 0.5, 2.0, 4.0, 15.0])
def test_pure_yaw_changes_odd_and_even_legs_by_the_law_of_cosines(platform, yaw_deg):
    psi = math.radians(yaw_deg)
    L = platform.leg_lengths(pose(yaw=psi))
    odd = math.sqrt(RB**2 + RP**2 - 2 * RB * RP * math.cos(DELTA - psi) + H**2)    # legs 1, 3, 5
    even = math.sqrt(RB**2 + RP**2 - 2 * RB * RP * math.cos(DELTA + psi) + H**2)   # legs 2, 4, 6
    np.testing.assert_allclose(L[0::2], odd, rtol=1e-13)
    np.testing.assert_allclose(L[1::2], even, rtol=1e-13)


@pytest.mark.parametrize('pitch_deg', [-6.0, -2.0, 2.0, 4.0])
def test_pure_pitch_keeps_mirror_pairs_equal_and_matches_hand_values(platform, pitch_deg):
    th = math.radians(pitch_deg)
    L = platform.leg_lengths(pose(pitch=th))
    # mirror symmetry about the x-z plane: legs 1↔2, 3↔6, 4↔5
    assert L[0] == pytest.approx(L[1], rel=1e-13)
    assert L[2] == pytest.approx(L[5], rel=1e-13)
    assert L[3] == pytest.approx(L[4], rel=1e-13)
    # leg 1 by hand: top joint p at −60° + α_p rotated about y, base joint b at −α_b
    ap, ab = math.radians(-60.0) + G.top_half_angle, -G.base_half_angle
    px, py = RP * math.cos(ap), RP * math.sin(ap)
    bx, by = RB * math.cos(ab), RB * math.sin(ab)
    leg1 = math.sqrt((px * math.cos(th) - bx) ** 2 + (py - by) ** 2 + (H - px * math.sin(th)) ** 2)
    assert L[0] == pytest.approx(leg1, rel=1e-13)
    assert pitch_deg * (L[0] - L[3]) != 0.0                  # pitch tilts the front legs against the rear


@pytest.mark.parametrize('dz', [-0.02, 0.01, 0.03])
def test_pure_heave_changes_all_legs_alike(platform, dz):
    d2 = RB**2 + RP**2 - 2 * RB * RP * math.cos(DELTA)
    np.testing.assert_allclose(platform.leg_lengths(pose(z=dz)), math.sqrt(d2 + (H + dz) ** 2), rtol=1e-13)


def test_rotation_matrix_is_rz_ry_rx():
    r, p, y = 0.1, -0.2, 0.3
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_matrix(r, p, y), Rz @ Ry @ Rx, atol=1e-15)


POSES = [
    pose(),
    pose(yaw=math.radians(4)),
    pose(pitch=math.radians(-3)),
    pose(yaw=math.radians(2), pitch=math.radians(2)),
    pose(x=0.01, y=-0.005, z=0.01, roll=0.02, pitch=-0.03, yaw=0.05),
    pose(z=-0.02, roll=-0.05),
]


@pytest.mark.parametrize('p', POSES)
def test_forward_kinematics_round_trip(platform, p):
    solved = platform.forward_kinematics(platform.leg_lengths(p))
    np.testing.assert_allclose(solved, p, atol=1e-10)


@pytest.mark.parametrize('p', POSES)
def test_jacobian_matches_finite_differences(platform, p):
    J = platform.jacobian(p)
    h = 1e-7
    for j in range(6):
        dp = np.zeros(6)
        dp[j] = h
        column = (platform.leg_lengths(p + dp) - platform.leg_lengths(p - dp)) / (2 * h)
        np.testing.assert_allclose(J[:, j], column, atol=1e-7)


def test_leg_rates_are_the_time_derivative_of_leg_lengths(platform):
    motion = BaseMotion.from_config({'yaw': [{'amplitude_deg': 3, 'frequency_hz': 0.5}],
                                     'pitch': [{'amplitude_deg': 2, 'frequency_hz': 0.6, 'phase_deg': 30}],
                                     'z': [{'amplitude_m': 0.01, 'frequency_hz': 0.4}],
                                     'roll': [{'amplitude_deg': 3, 'frequency_hz': 0.7}],
                                     'x': [{'amplitude_m': 0.005, 'frequency_hz': 0.3}]})
    t = np.linspace(0.1, 5.0, 25)
    h = 1e-6
    s = motion.sample(t)
    rates = platform.leg_rates(s.value, s.rate)
    fd = (platform.leg_lengths(motion.sample(t + h).value)
          - platform.leg_lengths(motion.sample(t - h).value)) / (2 * h)
    np.testing.assert_allclose(rates, fd, atol=1e-8)
    assert rates.shape == (6, t.size)
    np.testing.assert_allclose(platform.leg_rates(s.value[:, 3], s.rate[:, 3]), rates[:, 3], atol=1e-15)


def test_leg_rates_equal_the_jacobian_times_the_pose_rate(platform):
    rng = np.random.default_rng(3)
    P = rng.uniform(-1, 1, (6, 40)) * np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])[:, None]
    Q = rng.uniform(-1, 1, (6, 40))
    L, rates = platform.legs_and_rates(P, Q)
    J = platform.jacobian(P)
    np.testing.assert_allclose(rates, np.einsum('nij,jn->in', J, Q), atol=1e-13)
    np.testing.assert_allclose(L, platform.leg_lengths(P), atol=1e-15)


def test_vectorised_leg_lengths_equal_single_poses(platform):
    P = np.stack(POSES, axis=1)
    L = platform.leg_lengths(P)
    for k, p in enumerate(POSES):
        np.testing.assert_allclose(L[:, k], platform.leg_lengths(p), rtol=1e-15)


@pytest.mark.parametrize(('p', 'rate', 'match'), [
    (pose(yaw=math.radians(30)), None, 'above the longest 0.4400 m'),
    (pose(yaw=math.radians(-30)), None, 'above the longest'),
    (pose(pitch=math.radians(30)), None, 'above the longest'),
    (pose(roll=math.radians(-30)), None, 'above the longest'),
    (pose(z=0.06), None, 'above the longest'),
    (pose(z=-0.06), None, 'below the shortest 0.3600 m'),
    (pose(), pose(yaw=2.0), 'speed .* above the speed limit 0.1000 m/s'),
    (pose(), pose(z=0.2), 'speed'),
    (pose(yaw=math.nan), None, 'non-finite'),
])
def test_poses_beyond_the_limits_are_refused(platform, p, rate, match):
    with pytest.raises(WorkspaceError, match=match) as info:
        platform.check_pose(p, rate)
    if 'non-finite' not in match:
        assert str(info.value).startswith('leg_')
        assert info.value.leg in range(6)
        assert LEG_NAMES[info.value.leg] in str(info.value)


def test_workspace_error_names_the_leg_its_value_and_the_time(platform):
    t = np.array([0.0, 0.5, 1.0])
    P = np.stack([pose(), pose(yaw=math.radians(10)), pose(yaw=math.radians(30))], axis=1)
    with pytest.raises(WorkspaceError, match=r'at t = 1\.000 s') as info:
        platform.check_pose(P, times=t)
    L = platform.leg_lengths(P[:, 2])
    assert info.value.value == pytest.approx(L[info.value.leg])
    assert info.value.value > G.leg_max and info.value.limit == G.leg_max


@pytest.mark.parametrize('cfg', [
    {'yaw': [{'amplitude_deg': 2, 'frequency_hz': f}]} for f in (0.3, 0.5, 0.6)
] + [
    {'pitch': [{'amplitude_deg': 2, 'frequency_hz': f}]} for f in (0.3, 0.5, 0.6)
] + [
    {ax: [{'amplitude_deg': 2, 'frequency_hz': a}, {'amplitude_deg': 2, 'frequency_hz': b}]}
    for ax in ('yaw', 'pitch') for a, b in ((0.3, 0.5), (0.4, 0.6))
] + [
    {'yaw': [{'amplitude_deg': 2, 'frequency_hz': f}], 'pitch': [{'amplitude_deg': 2, 'frequency_hz': f}]}
    for f in (0.3, 0.5, 0.6)
])
def test_the_papers_cases_are_well_inside_the_limits(platform, cfg):
    check = check_motion(BaseMotion.from_config({**cfg, 'ramp_s': 2.0}), platform, horizon=60.0)
    assert check.peak_leg_use < 0.5                       # at most half the stroke
    assert check.peak_leg_speed < 0.5 * G.leg_speed_max


@pytest.mark.parametrize(('cfg', 'match'), [
    ({'yaw': [{'amplitude_deg': 30, 'frequency_hz': 0.02}]}, 'length .* above the longest'),
    ({'pitch': [{'amplitude_deg': 30, 'frequency_hz': 0.02}]}, 'length .* above the longest'),
    ({'yaw': [{'amplitude_deg': 30, 'frequency_hz': 0.3}]}, r'leg_\d (speed|length)'),   # whichever first
    ({'pitch': [{'amplitude_deg': 4, 'frequency_hz': 5.0}]}, 'speed .* above the speed limit'),
])
def test_motions_beyond_the_limits_are_refused(platform, cfg, match):
    with pytest.raises(WorkspaceError, match=match):
        check_motion(BaseMotion.from_config(cfg), platform, horizon=30.0)


@pytest.mark.parametrize(('kw', 'match'), [
    ({'base_radius': -0.1}, 'base_radius'),
    ({'top_radius': math.inf}, 'top_radius'),
    ({'base_half_angle': 0.0}, 'base_half_angle'),
    ({'top_half_angle': math.radians(60)}, 'top_half_angle'),
    ({'leg_min': 0.5, 'leg_max': 0.4}, 'leg_min'),
    ({'leg_max': 0.39}, 'home leg length'),
    ({'leg_min': 0.41, 'leg_max': 0.5}, 'home leg length'),
    ({'leg_speed_max': 0.0}, 'leg_speed_max'),
])
def test_invalid_geometry_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        StewartGeometry(**kw)


def test_leg_use_is_zero_at_home_and_one_at_the_stroke_ends(platform):
    h = platform.home_leg_length
    np.testing.assert_allclose(platform.leg_use([h, G.leg_max, G.leg_min, (h + G.leg_max) / 2]),
                               [0.0, 1.0, 1.0, 0.5], atol=1e-12)
