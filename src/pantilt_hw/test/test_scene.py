import math

import cv2
import numpy as np
import pytest

from pantilt_hw.scene import CameraParameters, SceneError, TargetScene, disc_coverage

ROWS, COLS = np.mgrid[0:480, 0:640]


def weighted_centroid(image, background):
    w = background - image.astype(float)
    return (w * COLS).sum() / w.sum(), (w * ROWS).sum() / w.sum()


def threshold_centroid(image, level=127):
    _, binary = cv2.threshold(image, level, 1, cv2.THRESH_BINARY_INV)
    m = cv2.moments(binary)
    return m['m10'] / m['m00'], m['m01'] / m['m00']


@pytest.mark.parametrize('u, v, r, tol', [
    (25.0, 25.0, 20.0, 1e-9), (33.77, 28.12, 20.0, 1e-3), (30.5, 30.5, 7.3, 1e-9), (30.21, 29.64, 7.3, 2e-3),
    (10.37, 9.81, 5.0, 3e-3), (30.0, 30.0, 19.99, 1e-9)])
def test_coverage_area_and_centroid_are_exact(u, v, r, tol):
    cov = disc_coverage(u, v, r, 0, 64, 0, 64)
    rows, cols = np.mgrid[0:64, 0:64]
    assert cov.min() >= 0.0 and cov.max() <= 1.0
    assert cov.sum() == pytest.approx(math.pi * r * r, abs=1e-9)
    assert (cov * cols).sum() / cov.sum() == pytest.approx(u, abs=tol)    # symmetric cases exact
    assert (cov * rows).sum() / cov.sum() == pytest.approx(v, abs=tol)


def test_coverage_of_interior_and_exterior_pixels():
    cov = disc_coverage(30.0, 30.0, 10.0, 0, 64, 0, 64)
    assert cov[30, 30] == pytest.approx(1.0)
    assert cov[30, 45] == 0.0
    assert 0.0 < cov[30, 40] < 1.0


@pytest.mark.parametrize('angle, offset, expected', [
    ((0.0, 0.0), (0.0, 0.0), (319.5, 239.5)),
    ((0.01, 0.0), (0.0, 0.0), (319.5 + 800 * math.tan(0.01), 239.5)),      # yawed left ⇒ target right
    ((0.0, 0.01), (0.0, 0.0), (319.5, 239.5 - 800 * math.tan(0.01))),      # nose down ⇒ target above
    ((0.02, -0.01), (0.02, -0.01), (319.5, 239.5)),                         # looking at the moved target
    ((0.0, 0.0), (0.01, 0.0), (319.5 - 800 * math.tan(0.01), 239.5)),      # target moved left
])
def test_project_follows_the_sign_conventions(angle, offset, expected):
    u, v = TargetScene(CameraParameters(noise_std=0.0, position_jitter_px=0.0)).project(angle, offset)
    assert u == pytest.approx(expected[0], abs=1e-9)
    assert v == pytest.approx(expected[1], abs=1e-9)


def test_rendered_centroid_equals_projection_without_noise():
    scene = TargetScene(CameraParameters(noise_std=0.0, position_jitter_px=0.0), seed=0)
    rng = np.random.default_rng(1)
    worst = 0.0
    for angle in rng.uniform(-0.05, 0.05, (40, 2)):
        image = scene.render(angle)
        u, v = scene.project(angle)
        cu, cv = weighted_centroid(image, 235.0)
        worst = max(worst, abs(cu - u), abs(cv - v))
    assert worst < 0.02
    assert worst < 2e-3    # what the exact coverage gives (8-bit rounding only)


def test_disc_size_and_levels():
    image = TargetScene(CameraParameters(noise_std=0.0, position_jitter_px=0.0)).render((0.0, 0.0))
    assert image.dtype == np.uint8 and image.shape == (480, 640)
    assert image.max() == 235 and image.min() == 20
    area = (235.0 - image.astype(float)).sum() / 215.0
    assert area == pytest.approx(math.pi * 20.0**2, rel=2e-3)


def test_occluded_and_off_screen_targets_leave_the_screen_only():
    scene = TargetScene(CameraParameters(noise_std=0.0, position_jitter_px=0.0))
    assert scene.render((0.0, 0.0), target_visible=False).min() == 235
    assert scene.render((0.5, 0.0)).min() == 235           # 0.5 rad: far outside the 640 px image
    assert scene.render((2.0, 0.0)).min() == 235           # behind the camera
    assert math.isnan(scene.project((2.0, 0.0))[0])


def test_disc_cut_by_the_image_border_is_drawn_partially():
    scene = TargetScene(CameraParameters(noise_std=0.0, position_jitter_px=0.0))
    u = 319.5 + 800 * math.tan(0.4)        # the centre 2 px inside the right border
    image = scene.render((0.4, 0.0))
    assert scene.project((0.4, 0.0))[0] == pytest.approx(u)
    assert 0 < (image < 128).sum() < math.pi * 400 * 0.7


def test_pixel_noise_level():
    grey = TargetScene(CameraParameters(background_level=128), seed=3)     # no clipping at 255
    blank = np.stack([grey.render((0.0, 0.0), target_visible=False) for _ in range(20)]).astype(float)
    assert blank.std() == pytest.approx(math.hypot(8.0, 12**-0.5), rel=0.02)   # noise + 8-bit rounding
    assert blank.mean() == pytest.approx(128.0, abs=0.1)


@pytest.mark.parametrize('jitter, low, high', [
    (0.05, 0.045, 0.065),     # default: docs/simulator.md, 0.054 px (pantilt_vision's weighted: 0.050)
    (0.0, 0.011, 0.023),      # pixel noise only: 0.017 px (weighted: 0.007)
])
def test_centroid_noise(jitter, low, high):
    scene = TargetScene(CameraParameters(position_jitter_px=jitter), seed=3)
    rng = np.random.default_rng(4)
    stds, errors = [], []
    for angle in rng.uniform(-0.02, 0.02, (6, 2)):
        u, v = scene.project(angle)
        c = np.array([threshold_centroid(scene.render(angle)) for _ in range(80)])
        stds.append(c.std(axis=0))
        errors.append(c - (u, v))
    assert low < float(np.mean(stds)) < high
    assert abs(float(np.mean(errors))) < 0.01                 # unbiased


def test_same_seed_same_images_and_render_into_reuses_the_buffer():
    a, b = TargetScene(seed=7), TargetScene(seed=7)
    out = np.zeros((480, 640), np.uint8)
    for angle in ((0.0, 0.0), (0.01, 0.0), (0.0, -0.01)):
        uv = a.render_into(out, angle)
        assert uv == a.project(angle)
        np.testing.assert_array_equal(out, b.render(angle))
    assert not np.array_equal(TargetScene(seed=8).render((0.0, 0.0)), TargetScene(seed=9).render((0.0, 0.0)))


def test_camera_info_k():
    params = CameraParameters(focal_px=700.0, principal_point=(300.0, 200.0), noise_std=0.0,
                              position_jitter_px=0.0)
    k = TargetScene(params).camera_info_k()
    assert k == (700.0, 0.0, 300.0, 0.0, 700.0, 200.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize('field, value', [
    ('width', 4), ('height', 640.5), ('focal_px', 0.0), ('focal_px', math.nan), ('principal_point', (1.0,)),
    ('target_distance_m', -1.0), ('target_radius_m', 0.0), ('target_radius_m', 3.0),
    ('background_level', 256), ('target_level', 240), ('noise_std', -1.0), ('noise_std', math.inf),
    ('bank_frames', 0), ('position_jitter_px', -0.1), ('position_jitter_px', math.nan)])
def test_invalid_parameters_are_refused(field, value):
    with pytest.raises(SceneError, match=field):
        CameraParameters(**{field: value})


def test_render_into_refuses_a_wrong_buffer():
    with pytest.raises(SceneError, match='out'):
        TargetScene(CameraParameters(noise_std=0.0)).render_into(np.zeros((480, 640), np.int16), (0.0, 0.0))
