"""Centroid tracker of the paper's section 3.1: threshold, negate, image moments, eq. 5 angles.

ROS-free. A frame goes through:

1. **threshold** (a fixed gray level, or Otsu's level computed on a subsampled histogram) into a 0/1
   target mask, **negated** so that the dark target on the white screen is 1 (``negate=False`` for a
   bright target on a dark background);
2. the **moments** m00, m10, m01 of eq. 4 on the mask (eq. 3 in discrete form) and the second central
   moments, which size the blob and detect clutter (``max_compactness``); when the mask is not one compact
   blob in the area limits, the largest connected component that is (``clutter_fallback``);
3. the found test: area m00 within [min_area_px, max_area_px] and the blob at least ``border_margin_px``
   away from the image border;
4. the **centroid** of eq. 2, either on the 0/1 mask (``CentroidMode.BINARY``, the paper's method) or,
   by default (``CentroidMode.WEIGHTED``), on the covered fraction of each pixel: 1 inside the eroded
   mask, 0 beyond the dilated mask, and on the edge band between the negated, normalised gray level
   f = (B − gray)/(B − D), B the screen level measured on the rim of a window 2 px around the blob and D
   the target level (mean of the eroded mask). An edge pixel then weighs the fraction of it the target
   covers, so the centroid of an anti-aliased target is exact to the gray-level quantisation, where a 0/1
   threshold of the edge is not; and only the edge band carries pixel noise;
5. the angles of eq. 5 relative to the principal point: yaw = atan((u − c_x)/f_x),
   pitch = atan((v − c_y)/f_y).

Coordinates: pixel (u, v) = (column, row), the centre of pixel i at coordinate i, x right, y down.
An optional tracking window around the last centroid (``roi_half_size_px``) is searched first; the whole
frame is searched when the target is not found wholly inside it.

:func:`image_view` turns the fields of a ``sensor_msgs/Image`` into the 2-D ``uint8`` array
:meth:`CentroidTracker.process` takes (a strided view without copy for ``mono8``), refusing data whose
size, step or encoding do not match with an :class:`ImageFormatError`.
"""

from __future__ import annotations

import enum
import math
import sys
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    'SUPPORTED_ENCODINGS',
    'CentroidMode',
    'CentroidTracker',
    'ImageFormatError',
    'Measurement',
    'ThresholdMode',
    'TrackerParameters',
    'image_view',
    'otsu_level',
    'pointing_angles',
]

SUPPORTED_ENCODINGS = ('mono8', '8UC1', 'bgr8', 'rgb8', 'mono16', '16UC1')

_REFINE_PAD_PX = 2
"""Rim (pixels) added around the mask's bounding box for the weighted centroid: every partly covered pixel
of a smooth target lies within one pixel of a mask pixel, so the outermost ring at two pixels is pure
background and gives the level B."""


class ImageFormatError(ValueError):
    """An image whose size, step, encoding or data do not fit together (or an array of the wrong kind)."""


class CentroidMode(enum.StrEnum):
    """How the centroid of eq. 2 weighs the pixels."""

    WEIGHTED = 'weighted'
    """Covered fractions from the negated gray levels on the edge band: sub-pixel exact (default)."""
    BINARY = 'binary'
    """The paper's 0/1 thresholded and negated image over the whole frame (search window)."""


class ThresholdMode(enum.StrEnum):
    """How the gray level separating target from screen is chosen."""

    FIXED = 'fixed'
    """``threshold_level`` as given."""
    OTSU = 'otsu'
    """Otsu's level on the histogram of every ``otsu_subsample``-th pixel per row and column."""


@dataclass(frozen=True)
class TrackerParameters:
    """Validated settings of :class:`CentroidTracker`.

    Attributes:
        mode: centroid weighting (:class:`CentroidMode` or its value).
        threshold_mode: fixed or Otsu level (:class:`ThresholdMode` or its value).
        threshold_level: gray level (0–255, 8-bit units); a pixel at or below it (``negate``) is target.
        negate: True for a dark target on a bright screen (the paper's set-up), False for bright on dark.
        min_area_px: smallest target area m00 (pixels) accepted as found.
        max_area_px: largest target area m00 (pixels) accepted as found.
        border_margin_px: the target is lost when a mask pixel lies within this many pixels of the image
            edge (1: it touches the outermost row or column); 0 disables the test.
        max_compactness: largest 2π(μ20 + μ02)/m00² of the mask still taken as one blob (1.0 for a disc,
            1.05 for a square, 2.1 for a 4:1 ellipse; two separate blobs give more); 0 disables the test.
        clutter_fallback: when the mask is not one compact blob in the area limits, take the largest
            connected component that is in the limits and clear of the border (else: target lost).
        roi_half_size_px: half size (pixels) of the tracking window searched first around the last
            centroid; 0 searches the whole frame every time.
        otsu_subsample: take every n-th pixel per row and column into Otsu's histogram.
        min_contrast: Otsu only: the target is lost when the two classes' mean gray levels differ by less
            (a uniform, target-free frame).
    """

    mode: CentroidMode = CentroidMode.WEIGHTED
    threshold_mode: ThresholdMode = ThresholdMode.FIXED
    threshold_level: int = 128
    negate: bool = True
    min_area_px: float = 20.0
    max_area_px: float = 50000.0
    border_margin_px: int = 1
    max_compactness: float = 4.0
    clutter_fallback: bool = True
    roi_half_size_px: int = 64
    otsu_subsample: int = 4
    min_contrast: float = 20.0

    def __post_init__(self) -> None:
        """Coerce the enum fields from their values and check every field.

        Raises:
            ValueError: ``'<field>: <reason>'`` for the first field out of its range.
        """
        for name, kind in (('mode', CentroidMode), ('threshold_mode', ThresholdMode)):
            value = getattr(self, name)
            if not isinstance(value, kind):
                try:
                    object.__setattr__(self, name, kind(value))
                except ValueError:
                    choices = ', '.join(m.value for m in kind)
                    raise ValueError(f'{name}: one of {choices} expected, got {value!r}') from None
        _check_int('threshold_level', self.threshold_level, 0, 255)
        if not isinstance(self.negate, bool):
            raise ValueError(f'negate: true or false expected, got {self.negate!r}')
        if not isinstance(self.clutter_fallback, bool):
            raise ValueError(f'clutter_fallback: true or false expected, got {self.clutter_fallback!r}')
        _check_float('min_area_px', self.min_area_px, 1.0, math.inf)
        _check_float('max_area_px', self.max_area_px, 1.0, math.inf)
        if self.max_area_px < self.min_area_px:
            raise ValueError(f'max_area_px: {self.max_area_px} is below min_area_px {self.min_area_px}')
        _check_int('border_margin_px', self.border_margin_px, 0, 10000)
        _check_float('max_compactness', self.max_compactness, 0.0, math.inf)
        if 0.0 < self.max_compactness < 1.0:
            raise ValueError(f'max_compactness: {self.max_compactness} is below 1 (a disc); 0 disables it')
        _check_int('roi_half_size_px', self.roi_half_size_px, 0, 100000)
        if 0 < self.roi_half_size_px < 8:
            raise ValueError(f'roi_half_size_px: {self.roi_half_size_px} is below 8 (0 disables the window)')
        _check_int('otsu_subsample', self.otsu_subsample, 1, 16)
        _check_float('min_contrast', self.min_contrast, 0.0, 255.0)


def _check_int(name: str, value: object, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f'{name}: an integer expected, got {value!r}')
    if not low <= value <= high:
        raise ValueError(f'{name}: {value} outside [{low}, {high}]')


def _check_float(name: str, value: object, low: float, high: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f'{name}: a number expected, got {value!r}')
    if math.isnan(value) or not low <= value <= high or (math.isinf(value) and high != math.inf):
        raise ValueError(f'{name}: {value} outside [{low}, {high}]')
    if math.isinf(value):
        raise ValueError(f'{name}: must be finite, got {value}')


@dataclass(frozen=True)
class Measurement:
    """The tracker's result for one frame.

    Attributes:
        found: the target was found (area in limits, clear of the border).
        u: centroid column x1 of eq. 2 in image pixel coordinates (NaN when lost).
        v: centroid row y1 of eq. 2 in image pixel coordinates (NaN when lost).
        m00: target area in pixels (eq. 4; weighted mode: sum of covered fractions). When lost: the area of
            the thresholded mask (0 if nothing is below the threshold), for diagnostics.
        yaw: eq. 5, atan((u − c_x)/f_x), rad (NaN when lost).
        pitch: eq. 5, atan((v − c_y)/f_y), rad (NaN when lost).
        reason: empty when found, else why the target is lost.
    """

    found: bool
    u: float
    v: float
    m00: float
    yaw: float
    pitch: float
    reason: str = ''


def pointing_angles(u: float, v: float, fx: float, fy: float, cx: float, cy: float) -> tuple[float, float]:
    """Eq. 5: the yaw and pitch (rad) of pixel (u, v) in the optical frame (x right, y down).

    Args:
        u: column (px).
        v: row (px).
        fx: focal length λ along x (px).
        fy: focal length λ along y (px).
        cx: principal point column (px).
        cy: principal point row (px).

    Returns:
        (yaw, pitch) = (atan((u − c_x)/f_x), atan((v − c_y)/f_y)), rad.
    """
    return math.atan((u - cx) / fx), math.atan((v - cy) / fy)


def otsu_level(image: np.ndarray, subsample: int = 1) -> tuple[int, float]:
    """Otsu's threshold of an 8-bit image: the middle of the levels maximising the between-class variance.

    Taking the middle of the maximising plateau (not its first level) puts the level half-way between the
    two gray levels of a clean two-level image, as a hand-picked threshold would.

    Args:
        image: 2-D uint8 array.
        subsample: histogram of every n-th pixel per row and column (n ≥ 1).

    Returns:
        (t, separation): pixels ≤ t form the dark class; separation is the difference of the two class
        means in gray levels (0 for a uniform image).
    """
    sample = image[::subsample, ::subsample] if subsample > 1 else image
    hist = cv2.calcHist([np.ascontiguousarray(sample)], [0], None, [256], [0, 256]).ravel().astype(np.float64)
    p = hist / hist.sum()
    omega = np.cumsum(p)
    mu = np.cumsum(p * np.arange(256))
    mu_t = mu[-1]
    denom = omega * (1.0 - omega)
    valid = denom > 1e-12
    between = np.zeros(256)
    between[valid] = (mu_t * omega[valid] - mu[valid]) ** 2 / denom[valid]
    best = between.max()
    if best <= 0.0:
        return int(np.clip(round(mu_t), 0, 255)), 0.0
    levels = np.flatnonzero(between >= best * (1.0 - 1e-9))
    level = (int(levels[0]) + int(levels[-1])) // 2
    dark_mean = mu[level] / omega[level]
    bright_mean = (mu_t - mu[level]) / (1.0 - omega[level])
    return level, float(bright_mean - dark_mean)


def image_view(data: bytes | bytearray | memoryview | np.ndarray, height: int, width: int, encoding: str,
               step: int, is_bigendian: bool = False, mono16_shift: int = 8) -> np.ndarray:
    """The 2-D uint8 gray image held by the fields of a ``sensor_msgs/Image``.

    ``mono8`` (and ``8UC1``) gives a strided view of ``data`` (no copy; padded rows honoured through the
    row stride). ``bgr8``/``rgb8`` are converted to gray (ITU-R 601 luma), ``mono16``/``16UC1`` scaled by
    2^-mono16_shift with saturation (8: the high byte), both by OpenCV straight from the strided view.

    Args:
        data: the message's ``data`` bytes.
        height: rows.
        width: columns.
        encoding: one of :data:`SUPPORTED_ENCODINGS`.
        step: bytes per row (≥ width × bytes per pixel).
        is_bigendian: byte order of 16-bit data.
        mono16_shift: right shift (bits, 0–8) taking 16-bit levels to 8-bit ones.

    Returns:
        A (height, width) uint8 array (read-only view for 8-bit mono data).

    Raises:
        ImageFormatError: unsupported encoding, zero size, step too small or data size ≠ step × height.
    """
    if encoding not in SUPPORTED_ENCODINGS:
        supported = ', '.join(SUPPORTED_ENCODINGS)
        raise ImageFormatError(f'unsupported encoding {encoding!r} (supported: {supported})')
    if height <= 0 or width <= 0:
        raise ImageFormatError(f'empty image {width}x{height}')
    channels = 3 if encoding in ('bgr8', 'rgb8') else 1
    depth = 2 if encoding in ('mono16', '16UC1') else 1
    row_bytes = width * channels * depth
    if step < row_bytes:
        raise ImageFormatError(f'step {step} below width {width} x {channels * depth} bytes = {row_bytes}')
    size = len(data) if not isinstance(data, np.ndarray) else data.nbytes
    if size != step * height:
        raise ImageFormatError(f'data holds {size} bytes, step {step} x height {height} = {step * height}')
    if not 0 <= mono16_shift <= 8:
        raise ImageFormatError(f'mono16_shift {mono16_shift} outside [0, 8]')
    if depth == 1 and channels == 1:
        return np.ndarray((height, width), np.uint8, buffer=data, strides=(step, 1))
    if channels == 3:
        view = np.ndarray((height, width, 3), np.uint8, buffer=data, strides=(step, 3, 1))
        code = cv2.COLOR_BGR2GRAY if encoding == 'bgr8' else cv2.COLOR_RGB2GRAY
        return cv2.cvtColor(view, code)
    view = np.ndarray((height, width), '>u2' if is_bigendian else '<u2', buffer=data, strides=(step, 2))
    if is_bigendian != (sys.byteorder == 'big') or step % 2:
        view = np.ascontiguousarray(view, dtype=np.uint16)   # OpenCV: native byte order, even row stride
    return cv2.convertScaleAbs(view, alpha=1.0 / (1 << mono16_shift))


@dataclass(frozen=True)
class _Blob:
    """A detected blob inside a search region, in full-image pixel coordinates."""

    area: float            # m00 of the 0/1 mask, px
    x0: int                # bounding box of the mask, inclusive
    y0: int
    x1: int
    y1: int
    u: float               # binary centroid
    v: float
    label: int = 0         # connected-component label (0: the whole mask is the blob)


class CentroidTracker:
    """Threshold, negate, moments (eqs. 2–4) and eq. 5 angles of a dark target on a white screen.

    Holds the last centroid for the optional tracking window; :meth:`reset` forgets it.
    """

    def __init__(self, params: TrackerParameters | None = None) -> None:
        """Create a tracker.

        Args:
            params: validated settings (defaults when None).
        """
        self.params = params if params is not None else TrackerParameters()
        self._last: tuple[float, float] | None = None
        self._kernel = np.ones((3, 3), np.uint8)
        self._lost_area = 0.0
        self._level = self.params.threshold_level
        self._labels: tuple[np.ndarray, int, int] | None = None
        self.last_search = 'none'
        """Where the last frame was searched: ``window``, ``frame`` or ``none`` (diagnostics, tests)."""

    def reset(self) -> None:
        """Forget the last centroid (the next frame is searched whole)."""
        self._last = None

    def process(self, image: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> Measurement:
        """Measure the target in one frame.

        Args:
            image: 2-D uint8 gray image (a strided view is fine), e.g. from :func:`image_view`.
            fx: focal length λ along x, px (eq. 5).
            fy: focal length λ along y, px.
            cx: principal point column, px.
            cy: principal point row, px.

        Returns:
            The :class:`Measurement`; ``found`` False with a ``reason`` when the target is lost.

        Raises:
            ImageFormatError: ``image`` is not a non-empty 2-D uint8 array.
            ValueError: non-finite intrinsics or a focal length ≤ 0.
        """
        if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
            kind = f'{image.dtype} {image.shape}' if isinstance(image, np.ndarray) else type(image).__name__
            raise ImageFormatError(f'a 2-D uint8 image expected, got {kind}')
        if image.size == 0:
            raise ImageFormatError(f'empty image of shape {image.shape}')
        if not (math.isfinite(fx) and math.isfinite(fy) and fx > 0 and fy > 0):
            raise ValueError(f'focal lengths must be finite and > 0, got fx={fx}, fy={fy}')
        if not (math.isfinite(cx) and math.isfinite(cy)):
            raise ValueError(f'principal point must be finite, got ({cx}, {cy})')
        p = self.params
        h, w = image.shape
        result: _Blob | str | None = None
        if p.roi_half_size_px > 0 and self._last is not None:
            r = p.roi_half_size_px
            lu, lv = self._last
            iu, iv = round(lu), round(lv)
            x0, y0, x1, y1 = max(0, iu - r), max(0, iv - r), min(w, iu + r + 1), min(h, iv + r + 1)
            if x1 - x0 >= 8 and y1 - y0 >= 8:
                window = self._detect(image, x0, y0, x1, y1)
                if isinstance(window, _Blob) and self._inside_window(window, x0, y0, x1, y1, w, h):
                    result = window
                    self.last_search = 'window'
        if result is None:
            result = self._detect(image, 0, 0, w, h)
            self.last_search = 'frame'
        if isinstance(result, str):
            self._last = None
            area, reason = self._lost_area, result
            return Measurement(False, math.nan, math.nan, area, math.nan, math.nan, reason)
        blob = result
        if p.border_margin_px > 0:
            m = p.border_margin_px
            if blob.x0 < m or blob.y0 < m or blob.x1 > w - 1 - m or blob.y1 > h - 1 - m:
                self._last = None
                return Measurement(False, math.nan, math.nan, blob.area, math.nan, math.nan,
                                   f'target within {m} px of the image border')
        if p.mode is CentroidMode.BINARY:
            u, v, area = blob.u, blob.v, blob.area
        else:
            refined = self._refine(image, blob)
            if isinstance(refined, str):
                self._last = None
                return Measurement(False, math.nan, math.nan, blob.area, math.nan, math.nan, refined)
            u, v, area = refined
        self._last = (u, v)
        yaw, pitch = pointing_angles(u, v, fx, fy, cx, cy)
        return Measurement(True, u, v, area, yaw, pitch, '')

    # -- stages -------------------------------------------------------------------------------------

    def _threshold(self, region: np.ndarray, level: int | None = None) -> np.ndarray | None:
        """Threshold and negate: the 0/1 uint8 target mask of ``region``.

        At ``level``, else at the parameter's level or Otsu's; None when Otsu's two classes differ by less
        than ``min_contrast`` (nothing to separate).
        """
        p = self.params
        if level is None:
            level = p.threshold_level
            if p.threshold_mode is ThresholdMode.OTSU:
                level, separation = otsu_level(region, p.otsu_subsample)
                if separation < p.min_contrast:
                    return None
            self._level = level
        kind = cv2.THRESH_BINARY_INV if p.negate else cv2.THRESH_BINARY
        return cv2.threshold(region, level, 1, kind)[1]

    def _detect(self, image: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> _Blob | str:
        """Find the blob in image[y0:y1, x0:x1]; a reason string when there is none in the limits."""
        p = self.params
        mask = self._threshold(image[y0:y1, x0:x1])
        self._lost_area = 0.0
        if mask is None:
            return f'no contrast: Otsu classes differ by less than min_contrast {p.min_contrast:g}'
        if cv2.countNonZero(mask) == 0:   # also spares cv2.moments, slow on an all-zero image
            return 'no pixel beyond the threshold'
        moments = cv2.moments(mask)
        area = moments['m00']
        self._lost_area = area
        compactness = 2.0 * math.pi * (moments['mu20'] + moments['mu02']) / (area * area)
        one_blob = p.max_compactness == 0.0 or compactness <= p.max_compactness
        if one_blob and p.min_area_px <= area <= p.max_area_px:
            u, v = moments['m10'] / area, moments['m01'] / area
            box = self._extent(mask, u, v, moments)
            bx0, by0, bx1, by1 = box
            return _Blob(area, bx0 + x0, by0 + y0, bx1 + x0, by1 + y0, u + x0, v + y0)
        if area < p.min_area_px:
            return f'area {area:.0f} px below min_area_px {p.min_area_px:g}'
        if not p.clutter_fallback:
            if not one_blob:
                return f'not one compact blob (compactness {compactness:.2f} > {p.max_compactness:g})'
            return f'area {area:.0f} px above max_area_px {p.max_area_px:g}'
        return self._largest_component(mask, x0, y0, image.shape)

    def _extent(self, mask: np.ndarray, u: float, v: float,
                moments: dict[str, float]) -> tuple[int, int, int, int]:
        """Inclusive bounding box (region coordinates) of the blob at (u, v), found in a window of ±3σ."""
        h, w = mask.shape
        area = moments['m00']
        hx = 3.0 * math.sqrt(max(moments['mu20'], 0.0) / area) + 3.0
        hy = 3.0 * math.sqrt(max(moments['mu02'], 0.0) / area) + 3.0
        x0, x1 = max(0, int(u - hx)), min(w, int(u + hx) + 2)
        y0, y1 = max(0, int(v - hy)), min(h, int(v + hy) + 2)
        window = mask[y0:y1, x0:x1]
        bx, by, bw, bh = cv2.boundingRect(window)
        # the window's box touches one of its edges that lies inside the mask: a mask pixel on that rim
        rim = bw > 0 and ((y0 > 0 and by == 0) or (y1 < h and by + bh == y1 - y0)
                          or (x0 > 0 and bx == 0) or (x1 < w and bx + bw == x1 - x0))
        if rim:   # the blob reaches beyond ±3σ (an odd shape or clutter): the box of the whole mask
            bx, by, bw, bh = cv2.boundingRect(mask)
            return bx, by, bx + bw - 1, by + bh - 1
        return bx + x0, by + y0, bx + x0 + bw - 1, by + y0 + bh - 1

    def _largest_component(self, mask: np.ndarray, x0: int, y0: int, shape: tuple[int, int]) -> _Blob | str:
        """Clutter: the largest 8-connected component in the area limits and clear of the border."""
        p = self.params
        h, w = shape
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        best = None
        m = p.border_margin_px
        for label in range(1, count):
            bx, by, bw, bh, area = (int(s) for s in stats[label])
            if not p.min_area_px <= area <= p.max_area_px:
                continue
            gx0, gy0, gx1, gy1 = bx + x0, by + y0, bx + x0 + bw - 1, by + y0 + bh - 1
            if m > 0 and (gx0 < m or gy0 < m or gx1 > w - 1 - m or gy1 > h - 1 - m):
                continue
            if best is None or area > best[0]:
                best = (area, label, gx0, gy0, gx1, gy1)
        if best is None:
            return f'clutter: {count - 1} blobs, none in the area limits and clear of the border'
        area, label, gx0, gy0, gx1, gy1 = best
        self._labels = (labels, x0, y0)   # labels of the search region at (x0, y0)
        cu, cv = centroids[label]
        return _Blob(float(area), gx0, gy0, gx1, gy1, float(cu) + x0, float(cv) + y0, label)

    def _refine(self, image: np.ndarray, blob: _Blob) -> tuple[float, float, float] | str:
        """Weighted centroid (eq. 2 with eqs. 3–4 on covered fractions) over the blob's box plus a rim.

        f(x, y) = 1 on the eroded mask (pixels whose neighbours are all target: fully covered), 0 beyond the
        dilated mask (pure screen), and (B − gray)/(B − D) on the edge band between, B being the mean of the
        window's rim and D the mean of the eroded mask. Only the edge band carries gray-level noise.

        Returns:
            (u, v, m00) in image pixels, or the reason the blob is refused.
        """
        h, w = image.shape
        pad = _REFINE_PAD_PX
        x0, y0 = max(0, blob.x0 - pad), max(0, blob.y0 - pad)
        x1, y1 = min(w, blob.x1 + pad + 1), min(h, blob.y1 + pad + 1)
        roi = image[y0:y1, x0:x1]
        rims = []
        if blob.y0 - pad >= 0:
            rims.append(roi[0])
        if blob.y1 + pad < h:
            rims.append(roi[-1])
        if blob.x0 - pad >= 0:
            rims.append(roi[:, 0])
        if blob.x1 + pad < w:
            rims.append(roi[:, -1])
        if not rims:
            rims = [roi[0], roi[-1], roi[:, 0], roi[:, -1]]
        rim = np.concatenate(rims)   # the corners twice, as four separate sums would count them
        background = float(rim.sum()) / float(rim.size)
        if blob.label and self._labels is not None:
            own = self._own_mask(blob.label, x0, y0, x1, y1)
        else:
            own = self._threshold(roi, self._level)
        interior = cv2.erode(own, self._kernel, borderType=cv2.BORDER_REPLICATE)
        outer = cv2.dilate(own, self._kernel)
        has_interior = cv2.countNonZero(interior) > 0
        if has_interior:
            target_level = cv2.mean(roi, interior)[0]
        else:       # a blob too thin for an interior: the darkest (brightest) pixel stands for D
            target_level = float(roi.min() if self.params.negate else roi.max())
        contrast = background - target_level if self.params.negate else target_level - background
        if contrast < 1.0:
            return f'no contrast between target and background ({contrast:.1f} gray levels)'
        f = roi.astype(np.float32)
        np.subtract(np.float32(background), f, out=f)
        f *= np.float32(1.0 / (background - target_level))
        if has_interior:
            np.copyto(f, 1.0, where=interior.view(bool))   # the eroded mask holds 0/1
        f *= outer
        moments = cv2.moments(f)
        area = moments['m00']
        if area < 0.25 * blob.area:
            return f'weighted area {area:.1f} px below a quarter of the mask area {blob.area:.0f} px'
        return x0 + moments['m10'] / area, y0 + moments['m01'] / area, area

    def _own_mask(self, label: int, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """0/1 mask of connected component ``label`` over image[y0:y1, x0:x1] (zero outside the labels)."""
        labels, lx0, ly0 = self._labels
        own = np.zeros((y1 - y0, x1 - x0), np.uint8)
        lh, lw = labels.shape
        ox0, oy0 = max(x0, lx0), max(y0, ly0)
        ox1, oy1 = min(x1, lx0 + lw), min(y1, ly0 + lh)
        if ox1 > ox0 and oy1 > oy0:
            inside = labels[oy0 - ly0:oy1 - ly0, ox0 - lx0:ox1 - lx0] == label
            own[oy0 - y0:oy1 - y0, ox0 - x0:ox1 - x0] = inside
        return own

    @staticmethod
    def _inside_window(blob: _Blob, x0: int, y0: int, x1: int, y1: int, w: int, h: int) -> bool:
        """The blob lies inside the tracking window, clear of its edges (image edges excepted)."""
        pad = _REFINE_PAD_PX + 1
        return ((x0 == 0 or blob.x0 >= x0 + pad) and (y0 == 0 or blob.y0 >= y0 + pad)
                and (x1 == w or blob.x1 <= x1 - 1 - pad) and (y1 == h or blob.y1 <= y1 - 1 - pad))
