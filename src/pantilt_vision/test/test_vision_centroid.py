"""Unit tests of pantilt_vision.centroid on synthetic renderings at known sub-pixel positions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pantilt_vision.centroid import (
    CentroidMode,
    CentroidTracker,
    ImageFormatError,
    Measurement,
    ThresholdMode,
    TrackerParameters,
    image_view,
    otsu_level,
    pointing_angles,
)
from pantilt_vision.synthetic import Screen, add_noise, encode, render_disc, render_square

FX, FY, CX, CY = 800.0, 780.0, 319.5, 239.5
W, H = 640, 480


def measure(image: np.ndarray, **params) -> Measurement:
    return CentroidTracker(TrackerParameters(**params)).process(image, FX, FY, CX, CY)


def positions(count: int, seed: int) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(100, 540)), float(rng.uniform(100, 380))) for _ in range(count)]


# -- sub-pixel accuracy ------------------------------------------------------------------------------

SHAPES = [('disc', 20.0), ('disc', 6.0), ('square', 30.0), ('square', 9.5)]


@pytest.mark.parametrize(('shape', 'size'), SHAPES)
def test_weighted_centroid_is_subpixel_exact_without_noise(shape, size):
    render = render_disc if shape == 'disc' else render_square
    tracker = CentroidTracker(TrackerParameters())
    for u, v in positions(12, seed=1):
        m = tracker.process(render(u, v, size), FX, FY, CX, CY)
        assert m.found, m.reason
        assert math.hypot(m.u - u, m.v - v) <= 0.05
    expected_area = math.pi * size**2 if shape == 'disc' else size**2
    assert m.m00 == pytest.approx(expected_area, rel=0.01)


def test_binary_mode_is_the_paper_threshold_and_not_subpixel_exact():
    # The paper's 0/1 image: centroid of the pixels at or below the threshold, m00 = their count.
    errors = []
    for u, v in positions(20, seed=2):
        image = render_disc(u, v, 20.0)
        m = measure(image, mode='binary')
        mask = image <= 128
        rows, cols = np.nonzero(mask)
        assert m.found
        assert m.m00 == mask.sum()
        assert (m.u, m.v) == pytest.approx((cols.mean(), rows.mean()), abs=1e-9)
        errors.append(math.hypot(m.u - u, m.v - v))
    assert max(errors) > 0.05          # a hard threshold of an anti-aliased edge is not sub-pixel exact
    assert max(errors) < 0.2


@pytest.mark.parametrize(('std', 'tolerance'), [(3.0, 0.03), (8.0, 0.06)])
def test_weighted_centroid_with_noise_beats_binary(std, tolerance):
    weighted, binary = [], []
    for k, (u, v) in enumerate(positions(16, seed=3)):
        image = add_noise(render_disc(u, v, 20.0), std, seed=k)
        m = measure(image)
        b = measure(image, mode='binary')
        assert m.found and b.found, m.reason
        weighted.append(math.hypot(m.u - u, m.v - v))
        binary.append(math.hypot(b.u - u, b.v - v))
    assert max(weighted) <= tolerance
    assert np.sqrt(np.mean(np.square(weighted))) < 0.5 * np.sqrt(np.mean(np.square(binary)))


def test_bright_target_on_dark_screen_with_negate_false():
    screen = Screen(background_level=15.0, target_level=220.0)
    m = measure(render_disc(301.3, 222.8, 15.0, screen), negate=False)
    assert m.found
    assert (m.u, m.v) == pytest.approx((301.3, 222.8), abs=0.05)
    assert not measure(render_disc(301.3, 222.8, 15.0, screen)).found   # negate=True sees the screen


# -- eq. 5 ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize(('u', 'v'), [(319.5, 239.5), (419.5, 239.5), (319.5, 139.5), (100.25, 400.75)])
def test_angles_follow_eq5(u, v):
    m = measure(render_disc(u, v, 12.0))
    assert m.found
    assert m.yaw == pytest.approx(math.atan((m.u - CX) / FX), abs=1e-12)
    assert m.pitch == pytest.approx(math.atan((m.v - CY) / FY), abs=1e-12)
    assert m.yaw == pytest.approx(math.atan((u - CX) / FX), abs=0.05 / FX)
    assert m.pitch == pytest.approx(math.atan((v - CY) / FY), abs=0.05 / FY)


def test_angle_signs_x_right_y_down():
    yaw, pitch = pointing_angles(420.0, 100.0, FX, FY, CX, CY)
    assert yaw > 0 and pitch < 0
    assert pointing_angles(CX, CY, FX, FY, CX, CY) == (0.0, 0.0)


@pytest.mark.parametrize(('fx', 'fy', 'cx', 'cy'), [(0.0, 1.0, 0.0, 0.0), (1.0, -2.0, 0.0, 0.0),
                                                     (math.nan, 1.0, 0.0, 0.0), (1.0, 1.0, math.inf, 0.0)])
def test_process_refuses_bad_intrinsics(fx, fy, cx, cy):
    with pytest.raises(ValueError):
        CentroidTracker().process(render_disc(300, 200, 10), fx, fy, cx, cy)


# -- found / lost ----------------------------------------------------------------------------------------

def test_absent_target_is_lost():
    m = measure(np.full((H, W), 235, np.uint8))
    assert not m.found and m.m00 == 0.0
    assert math.isnan(m.u) and math.isnan(m.yaw) and math.isnan(m.pitch)
    assert 'threshold' in m.reason


@pytest.mark.parametrize(('radius', 'min_area', 'max_area', 'found'), [
    (10.0, 20.0, 50000.0, True),
    (2.0, 20.0, 50000.0, False),      # 12.6 px < min_area
    (20.0, 20.0, 1000.0, False),      # 1257 px > max_area
    (20.0, 1200.0, 1300.0, True),
])
def test_area_limits(radius, min_area, max_area, found):
    m = measure(render_disc(320.2, 240.7, radius), min_area_px=min_area, max_area_px=max_area,
                clutter_fallback=False)
    assert m.found is found
    if not found:
        assert 'area' in m.reason


@pytest.mark.parametrize(('u', 'margin', 'found'), [
    (19.5, 1, False),   # left edge at -0.5: column 0 fully covered -> touches
    (20.6, 1, True),    # column 0 covered < half: the mask starts at column 1
    (20.6, 3, False),
    (19.5, 0, True),    # test disabled
    (618.4, 1, True),   # right edge at 638.4: column 639 uncovered
    (619.5, 1, False),  # right edge at 639.5: column 639 fully covered
])
def test_border(u, margin, found):
    m = measure(render_disc(u, 240.0, 20.0), border_margin_px=margin)
    assert m.found is found, m.reason
    if not found:
        assert 'border' in m.reason


def test_target_cut_by_the_border_vertical():
    assert not measure(render_disc(320.0, 475.0, 20.0)).found
    assert not measure(render_disc(320.0, 5.0, 20.0)).found


def test_two_blobs_take_the_largest_component():
    image = np.minimum(render_disc(150.3, 120.6, 20.0), render_disc(450.2, 330.4, 10.0))
    m = measure(image)
    assert m.found
    assert (m.u, m.v) == pytest.approx((150.3, 120.6), abs=0.05)
    assert m.m00 == pytest.approx(math.pi * 400, rel=0.01)


def test_two_blobs_without_fallback_are_lost_as_clutter():
    image = np.minimum(render_disc(150.3, 120.6, 20.0), render_disc(450.2, 330.4, 10.0))
    m = measure(image, clutter_fallback=False)
    assert not m.found and 'compact' in m.reason


def test_clutter_fallback_skips_components_out_of_limits():
    # A large dark region on the border plus a small target: the target is the component that passes.
    image = render_disc(300.4, 250.2, 15.0)
    image[:, :60] = 20
    m = measure(image)
    assert m.found
    assert (m.u, m.v) == pytest.approx((300.4, 250.2), abs=0.05)
    image[:, 280:] = 20                      # now nothing passes
    m = measure(image)
    assert not m.found and 'clutter' in m.reason


def test_small_speck_far_away_does_not_bias_the_weighted_centroid():
    image = render_disc(320.3, 240.2, 20.0)
    image[30, 600] = 0
    m = measure(image)
    assert m.found
    assert (m.u, m.v) == pytest.approx((320.3, 240.2), abs=0.05)
    binary = measure(image, mode='binary')   # the paper's global moments are pulled by the speck
    assert binary.u - 320.3 > 0.15


def _box(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(mask)
    return int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max())


def _reference_extent(mask: np.ndarray, u: float, v: float,
                      moments: dict) -> tuple[tuple[int, int, int, int], bool]:
    """The blob's box by its definition: the ±3σ window's mask pixels, or the whole mask's (True) if any is
    on a rim of the window that lies inside the mask."""
    h, w = mask.shape
    area = moments['m00']
    hx = 3.0 * math.sqrt(max(moments['mu20'], 0.0) / area) + 3.0
    hy = 3.0 * math.sqrt(max(moments['mu02'], 0.0) / area) + 3.0
    x0, x1 = max(0, int(u - hx)), min(w, int(u + hx) + 2)
    y0, y1 = max(0, int(v - hy)), min(h, int(v + hy) + 2)
    window = mask[y0:y1, x0:x1]
    if ((y0 > 0 and window[0].any()) or (y1 < h and window[-1].any())
            or (x0 > 0 and window[:, 0].any()) or (x1 < w and window[:, -1].any())):
        return _box(mask), True
    bx0, by0, bx1, by1 = _box(window)
    return (bx0 + x0, by0 + y0, bx1 + x0, by1 + y0), False


def test_blob_box_is_the_windows_or_the_whole_masks():
    cv2 = pytest.importorskip('cv2')
    rng = np.random.default_rng(7)
    tracker = CentroidTracker()
    whole = left_out = 0
    for _ in range(300):
        image = render_disc(float(rng.uniform(25, 103)), float(rng.uniform(25, 103)),
                            float(rng.uniform(3, 20)), Screen(width=128, height=128))
        for _ in range(int(rng.integers(0, 3))):   # specks anywhere
            image[rng.integers(0, 128), rng.integers(0, 128)] = 0
        mask = (image <= 128).astype(np.uint8)
        if rng.random() < 0.5:   # and one about where the blob's ±3σ window ends
            m = cv2.moments(mask)
            reach = 3.0 * math.sqrt(m['mu20'] / m['m00']) + 3.0 + float(rng.integers(-1, 3))
            col = min(127, int(m['m10'] / m['m00'] + reach))
            mask[int(m['m01'] / m['m00']), col] = 1
        moments = cv2.moments(mask)
        u, v = moments['m10'] / moments['m00'], moments['m01'] / moments['m00']
        expected, of_whole_mask = _reference_extent(mask, u, v, moments)
        whole += of_whole_mask
        left_out += expected != _box(mask)   # a speck beyond the window, not in the blob's box
        assert tracker._extent(mask, u, v, moments) == expected
    assert whole > 10 and left_out > 10   # both branches were taken


# -- threshold choice ------------------------------------------------------------------------------------

def test_otsu_level_is_midway_on_a_two_level_image():
    image = render_disc(320, 240, 40.0)
    level, separation = otsu_level(image, 1)
    assert 100 <= level <= 155
    assert separation > 150
    assert otsu_level(np.full((50, 50), 99, np.uint8))[1] == 0.0


def test_otsu_tracks_a_dim_target_that_the_fixed_level_misses():
    screen = Screen(background_level=200.0, target_level=150.0)
    image = add_noise(render_disc(333.3, 211.1, 20.0, screen), 2.0)
    assert not measure(image).found                                   # nothing at or below 128
    m = measure(image, threshold_mode='otsu')
    assert m.found, m.reason
    assert (m.u, m.v) == pytest.approx((333.3, 211.1), abs=0.05)


def test_otsu_on_a_target_free_noisy_frame_reports_no_contrast():
    m = measure(add_noise(np.full((H, W), 235, np.uint8), 5.0), threshold_mode='otsu')
    assert not m.found and 'contrast' in m.reason


# -- tracking window ---------------------------------------------------------------------------------------

def test_tracking_window_follows_and_falls_back_to_the_whole_frame():
    tracker = CentroidTracker(TrackerParameters(roi_half_size_px=40))
    first = tracker.process(render_disc(200.25, 200.5, 15.0), FX, FY, CX, CY)
    assert first.found and tracker.last_search == 'frame'
    near = tracker.process(render_disc(205.75, 198.0, 15.0), FX, FY, CX, CY)
    assert near.found and tracker.last_search == 'window'
    assert (near.u, near.v) == pytest.approx((205.75, 198.0), abs=0.05)
    far = tracker.process(render_disc(500.5, 350.25, 15.0), FX, FY, CX, CY)    # jumped out of the window
    assert far.found and tracker.last_search == 'frame'
    assert (far.u, far.v) == pytest.approx((500.5, 350.25), abs=0.05)
    edge = tracker.process(render_disc(500.5 + 30.0, 350.25, 15.0), FX, FY, CX, CY)   # cut by the window
    assert edge.found and tracker.last_search == 'frame'
    assert edge.u == pytest.approx(530.5, abs=0.05)
    lost = tracker.process(np.full((H, W), 235, np.uint8), FX, FY, CX, CY)
    assert not lost.found
    tracker.process(render_disc(100.0, 100.0, 15.0), FX, FY, CX, CY)
    assert tracker.last_search == 'frame'                                  # no window after a loss


def test_window_gives_the_same_result_as_the_whole_frame():
    image = add_noise(render_disc(250.4, 260.7, 18.0), 4.0)
    whole = measure(image)
    tracker = CentroidTracker(TrackerParameters(roi_half_size_px=60))
    tracker.process(image, FX, FY, CX, CY)
    windowed = tracker.process(image, FX, FY, CX, CY)
    assert tracker.last_search == 'window'
    assert (windowed.u, windowed.v, windowed.m00) == pytest.approx((whole.u, whole.v, whole.m00), abs=1e-6)


# -- image layouts -------------------------------------------------------------------------------------

@pytest.mark.parametrize('encoding', ['mono8', '8UC1', 'bgr8', 'rgb8', 'mono16', '16UC1'])
@pytest.mark.parametrize('pad', [0, 3, 64])
def test_all_encodings_with_padded_rows(encoding, pad):
    image = render_disc(311.7, 207.2, 16.0)
    data, step = encode(image, encoding, pad)
    view = image_view(data, H, W, encoding, step)
    assert view.shape == (H, W) and view.dtype == np.uint8
    np.testing.assert_array_equal(view, image)
    m = CentroidTracker().process(view, FX, FY, CX, CY)
    assert (m.u, m.v) == pytest.approx((311.7, 207.2), abs=0.05)


def test_mono16_big_endian():
    image = render_disc(300.0, 200.0, 10.0)
    data, step = encode(image, 'mono16', 2, bigendian=True)
    np.testing.assert_array_equal(image_view(data, H, W, 'mono16', step, is_bigendian=True), image)


def test_mono8_view_copies_nothing():
    image = render_disc(300.0, 200.0, 10.0)
    data, step = encode(image, 'mono8', 16)
    view = image_view(data, H, W, 'mono8', step)
    assert np.shares_memory(view, np.frombuffer(data, np.uint8))
    assert view.strides == (step, 1)


@pytest.mark.parametrize(('height', 'width', 'encoding', 'step', 'size', 'fragment'), [
    (480, 640, 'yuv422', 1280, 480 * 1280, 'unsupported encoding'),
    (480, 640, 'bgra8', 2560, 480 * 2560, 'unsupported encoding'),
    (0, 640, 'mono8', 640, 0, 'empty'),
    (480, 0, 'mono8', 0, 0, 'empty'),
    (480, 640, 'mono8', 639, 480 * 639, 'step'),
    (480, 640, 'bgr8', 640, 480 * 640, 'step'),
    (480, 640, 'mono16', 640, 480 * 640, 'step'),
    (480, 640, 'mono8', 640, 480 * 640 - 1, 'bytes'),
    (480, 640, 'mono8', 640, 480 * 640 + 640, 'bytes'),
    (480, 640, 'mono8', 700, 480 * 640, 'bytes'),
])
def test_mismatched_layouts_are_refused_with_a_reason(height, width, encoding, step, size, fragment):
    with pytest.raises(ImageFormatError, match=fragment):
        image_view(bytes(size), height, width, encoding, step)


@pytest.mark.parametrize('image', [np.zeros((0, 0), np.uint8), np.zeros((10, 10), np.uint16),
                                   np.zeros((10, 10, 3), np.uint8), np.zeros(10, np.uint8)])
def test_process_refuses_non_mono8_arrays(image):
    with pytest.raises(ImageFormatError):
        CentroidTracker().process(image, FX, FY, CX, CY)


def test_tiny_images():
    assert not measure(np.full((1, 1), 0, np.uint8)).found          # touches the border
    assert not measure(np.full((1, 1), 255, np.uint8)).found
    m = measure(np.pad(np.zeros((5, 5), np.uint8), 3, constant_values=235), min_area_px=1.0)
    assert m.found and (m.u, m.v) == pytest.approx((5.0, 5.0))


# -- parameters ---------------------------------------------------------------------------------------

def test_defaults_and_enum_values():
    p = TrackerParameters(mode='binary', threshold_mode='otsu')
    assert p.mode is CentroidMode.BINARY and p.threshold_mode is ThresholdMode.OTSU
    assert TrackerParameters().mode is CentroidMode.WEIGHTED


@pytest.mark.parametrize(('field', 'value'), [
    ('mode', 'fuzzy'), ('threshold_mode', 'adaptive'), ('threshold_level', 256), ('threshold_level', -1),
    ('threshold_level', 12.5), ('threshold_level', True), ('negate', 1), ('min_area_px', 0.0),
    ('min_area_px', math.nan), ('max_area_px', math.inf), ('max_area_px', 10.0), ('border_margin_px', -1),
    ('max_compactness', 0.5), ('max_compactness', -1.0), ('roi_half_size_px', 4), ('roi_half_size_px', -1),
    ('otsu_subsample', 0), ('min_contrast', 300.0), ('clutter_fallback', 'yes'),
])
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=f'^{field}: '):
        TrackerParameters(**{field: value})


def test_parameters_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TrackerParameters().threshold_level = 3
