"""The camera's view: a pinhole camera on the tilt table looking at a dark disc on a white screen.

The paper's experiment (section 4, Fig. 2(b), Fig. 4) keeps a fixed target on a white screen straight
ahead of the pan/tilt platform at the centre of the image. This module renders that image for a camera
attitude, fast enough for the in-process experiment harness (well under 1 ms per 640×480 frame):

- World frame REP-103 (x forward, y left, z up); the camera attitude is ``Rz(pan)·Ry(tilt)`` (pan = yaw
  about +z, positive left; tilt = pitch about +y, positive nose down). The optical frame is x right, y
  down, z forward; pixel (u, v) = (column, row), the centre of pixel i at coordinate i.
- The target's centre sits at ``Rz(yaw_t)·Ry(pitch_t)·(D, 0, 0)`` where ``(yaw_t, pitch_t)`` is the
  target offset (rad, same conventions as the camera attitude; (0, 0) = straight ahead); so a camera
  attitude equal to the offset puts the target exactly at the principal point.
- The disc is drawn as a circle of radius ``f·R/D`` pixels centred at the projection of its centre
  (:meth:`TargetScene.project`). Its true perspective image is an ellipse whose centre lies off the
  projected centre by ``f·(tan(φ+ρ) + tan(φ−ρ))/2 − f·tan φ ≈ f·ρ²·tan φ·sec² φ`` along the off-axis
  direction (φ the target's angle off the optical axis, ρ = atan(R/D) its angular radius): 0.0175 px at
  φ = 2°, 0.044 px at 5° for the default disc (ρ = 0.025 rad), i.e. a relative scale error ρ² = 6.3e-4 of
  the measured angle. That is the error bound of taking the projection as a circle.
- Anti-aliasing is the exact area of each pixel covered by the disc, from the closed-form area of the
  disc below-left of a corner (no supersampling). Exact box coverage has a Fourier transform that
  vanishes at every non-zero integer frequency, so the centroid of the (background − image) weights
  equals the disc's centre up to the small ``x·w`` aliasing terms and the 8-bit rounding: measured
  ≤ 1e-3 px without noise (test_scene.py).
- Centroid noise: the pixel noise is small for a sub-pixel centroid (an edge band carries it), so the
  noise budget of issue 3 (about 0.05 px) is met by a per-frame Gaussian jitter of the target's image
  position (``position_jitter_px``) on top of a moderate pixel noise (``noise_std``).
- Pixel noise is Gaussian, drawn from a bank of pre-generated full noise frames: each frame picks one
  bank frame, one of ``OFFSET_STEPS²`` offsets (steps of ``OFFSET_STRIDE_PX`` px, larger than the disc,
  so the noise under the disc in two frames comes from disjoint samples) and whether its rows are
  mirrored, with the scene's seeded generator. The frame-to-frame noise is thus an i.i.d. draw from
  ``2·bank_frames·OFFSET_STEPS²`` (144 by default) noise fields: white, at a fraction of the cost of fresh
  noise per frame. The bank itself (about 0.1 s to generate at 640×480) is generated once per process
  and camera geometry/noise level from a fixed seed and shared by all scenes (an experiment harness builds
  one scene per run); the scene's seed drives the picks and the position jitter, so the same seed gives
  the same images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

#: Offsets of the noise bank per axis (a grid of OFFSET_STEPS × OFFSET_STEPS positions).
OFFSET_STEPS = 3
#: Distance between two noise-bank offsets, px (larger than the default disc's bounding box, 42 px).
OFFSET_STRIDE_PX = 48


class SceneError(ValueError):
    """An invalid camera or scene parameter, or an invalid render request."""


@dataclass(frozen=True)
class CameraParameters:
    """The simulated camera and its target.

    Attributes:
        width: image width, px.
        height: image height, px.
        focal_px: focal length λ, px (K[0] = K[4]).
        principal_point: (c_x, c_y), px; None = the image centre ((w−1)/2, (h−1)/2).
        target_distance_m: distance D from the camera to the target screen, m.
        target_radius_m: radius R of the dark disc, m (the default gives a 20 px disc).
        background_level: gray level of the white screen, 0..255.
        target_level: gray level of the disc, 0..255 (darker than the screen).
        noise_std: standard deviation of the Gaussian pixel noise, gray levels (0 = none). The default 8
            alone gives pantilt_vision's weighted centroid a noise of 0.007 px (0.00087 px per gray
            level) and a binary threshold + moments centroid 0.017 px; reaching 0.05 px by pixel noise
            alone would take σ ≈ 57, which floods the threshold (docs/simulator.md).
        position_jitter_px: standard deviation of a per-frame Gaussian displacement of the target's
            image, px per axis (mount micro-vibration, air and lens effects, everything the pixel noise
            does not model). The default 0.05 brings the tracker's centroid noise to about 0.05 px, the
            figure of issue 3; 0 = pixel noise only.
        bank_frames: number of pre-generated full noise frames.
    """

    width: int = 640
    height: int = 480
    focal_px: float = 800.0
    principal_point: tuple[float, float] | None = None
    target_distance_m: float = 2.0
    target_radius_m: float = 0.05
    background_level: int = 235
    target_level: int = 20
    noise_std: float = 8.0
    position_jitter_px: float = 0.05
    bank_frames: int = 8

    def __post_init__(self) -> None:
        """Refuse parameters that cannot describe a camera looking at a dark disc."""
        if not (isinstance(self.width, int) and isinstance(self.height, int)):
            raise SceneError(f'width/height: integers expected, got {self.width!r}, {self.height!r}')
        if not (8 <= self.width <= 8192 and 8 <= self.height <= 8192):
            raise SceneError(f'width/height: 8..8192 px expected, got {self.width}×{self.height}')
        if not (math.isfinite(self.focal_px) and self.focal_px > 0.0):
            raise SceneError(f'focal_px: a finite positive focal length expected, got {self.focal_px!r}')
        if self.principal_point is not None:
            pp = tuple(float(v) for v in self.principal_point)
            if len(pp) != 2 or not all(math.isfinite(v) for v in pp):
                raise SceneError(f'principal_point: two finite values expected, got {self.principal_point!r}')
            object.__setattr__(self, 'principal_point', pp)
        if not (math.isfinite(self.target_distance_m) and self.target_distance_m > 0.0):
            raise SceneError(f'target_distance_m: positive expected, got {self.target_distance_m!r}')
        if not (math.isfinite(self.target_radius_m) and 0.0 < self.target_radius_m < self.target_distance_m):
            raise SceneError(f'target_radius_m: positive and below target_distance_m expected, '
                             f'got {self.target_radius_m!r}')
        for name in ('background_level', 'target_level'):
            value = getattr(self, name)
            if not (isinstance(value, int) and 0 <= value <= 255):
                raise SceneError(f'{name}: an integer gray level 0..255 expected, got {value!r}')
        if self.target_level >= self.background_level:
            raise SceneError(
                f'target_level: must be darker than background_level ({self.background_level}), '
                f'got {self.target_level}')
        if not (math.isfinite(self.noise_std) and 0.0 <= self.noise_std <= 100.0):
            raise SceneError(f'noise_std: 0..100 gray levels expected, got {self.noise_std!r}')
        if not (math.isfinite(self.position_jitter_px) and 0.0 <= self.position_jitter_px <= 10.0):
            raise SceneError(f'position_jitter_px: 0..10 px expected, got {self.position_jitter_px!r}')
        if not (isinstance(self.bank_frames, int) and 1 <= self.bank_frames <= 64):
            raise SceneError(f'bank_frames: an integer 1..64 expected, got {self.bank_frames!r}')

    @property
    def centre(self) -> tuple[float, float]:
        """Principal point (c_x, c_y), px."""
        if self.principal_point is not None:
            return self.principal_point
        return ((self.width - 1) / 2.0, (self.height - 1) / 2.0)

    @property
    def disc_radius_px(self) -> float:
        """Radius of the rendered disc, px (f·R/D)."""
        return self.focal_px * self.target_radius_m / self.target_distance_m


_BANKS: dict[tuple[int, int, int, float, int], tuple[np.ndarray, np.ndarray]] = {}
_BANK_SEED = 20260101


def _noise_bank(width: int, height: int, frames: int, noise_std: float,
                background_level: int) -> tuple[np.ndarray, np.ndarray]:
    """The shared noise bank: float32 noise (gray levels) and the noisy uint8 screen, padded for offsets."""
    key = (width, height, frames, float(noise_std), background_level)
    bank = _BANKS.get(key)
    if bank is None:
        pad = (OFFSET_STEPS - 1) * OFFSET_STRIDE_PX
        rng = np.random.default_rng(_BANK_SEED)
        noise = rng.standard_normal((frames, height + pad, width + pad), dtype=np.float32)
        noise *= np.float32(noise_std)
        screen = np.clip(np.rint(noise + np.float32(background_level)), 0, 255).astype(np.uint8)
        if len(_BANKS) >= 2:
            _BANKS.pop(next(iter(_BANKS)))
        bank = _BANKS[key] = (noise, screen)
    return bank


def _quarter_integral(x: np.ndarray, r: float) -> np.ndarray:
    """S(x) = ∫₀ˣ √(r² − X²) dX for x in [−r, r] (the half-chord's antiderivative), px²."""
    x = np.clip(x, -r, r)
    return 0.5 * (x * np.sqrt(np.maximum(r * r - x * x, 0.0)) + r * r * np.arcsin(x / r))


def disc_area_below_left(x: np.ndarray, y: np.ndarray, r: float) -> np.ndarray:
    """Area of the disc X² + Y² ≤ r² with X ≤ x and Y ≤ y (closed form), px².

    F(x, y) = ∫_{−r}^{a} [s(X) + clip(y, −s(X), s(X))] dX with a = clip(x, −r, r), s = √(r² − X²): the
    clip is sign(y)·s where |X| ≥ t = √(r² − y²) and y inside, so F needs the half-chord's antiderivative
    S only at a and ±t (1-D: no transcendental function on the 2-D grid). The pixel coverage is the
    second difference of F over the pixel's corners.

    Args:
        x: corner abscissae relative to the disc's centre, px, shape (1, n).
        y: corner ordinates relative to the disc's centre, px, shape (m, 1).
        r: disc radius, px.

    Returns:
        F at the corners, px², shape (m, n).
    """
    a = np.clip(x, -r, r)
    t = np.sqrt(np.maximum(r * r - y * y, 0.0))
    s_a = _quarter_integral(a, r)
    s_t = _quarter_integral(t, r)
    s_lo = -0.25 * math.pi * r * r                     # S(−r)
    i1 = np.where(a < -t, s_a, -s_t) - s_lo            # ∫ s over [−r, min(a, −t)] (S is odd)
    i3 = np.where(a > t, s_a, s_t) - s_t               # ∫ s over [t, max(a, t)]
    inside = np.maximum(0.0, np.minimum(a, t) + t)     # length of [−t, t] ∩ [−r, a]
    return (s_a - s_lo) + np.sign(y) * (i1 + i3) + y * inside


def disc_coverage(u: float, v: float, r: float, x0: int, x1: int, y0: int, y1: int) -> np.ndarray:
    """Exact area of each pixel of columns x0..x1−1, rows y0..y1−1 covered by a disc.

    Args:
        u: disc centre column, px (pixel i spans [i − 0.5, i + 0.5]).
        v: disc centre row, px.
        r: disc radius, px.
        x0: first column of the window.
        x1: one past the last column.
        y0: first row of the window.
        y1: one past the last row.

    Returns:
        Coverage in [0, 1], shape (y1 − y0, x1 − x0).
    """
    xs = np.arange(x0, x1 + 1, dtype=float) - 0.5 - u
    ys = np.arange(y0, y1 + 1, dtype=float) - 0.5 - v
    f = disc_area_below_left(xs[None, :], ys[:, None], r)
    cov = f[1:, 1:] - f[:-1, 1:] - f[1:, :-1] + f[:-1, :-1]
    return np.clip(cov, 0.0, 1.0)


class TargetScene:
    """Renders what the camera sees for a camera attitude.

    Args:
        params: camera and target.
        seed: seed of the noise bank and of the per-frame bank choice (same seed and same calls ⇒ the
            same images).
    """

    def __init__(self, params: CameraParameters | None = None, seed: int | None = None) -> None:
        """Take the (shared) noise bank; the first scene of a geometry generates it."""
        self.params = params if params is not None else CameraParameters()
        p = self.params
        self._rng = np.random.default_rng(seed)
        self._cx, self._cy = p.centre
        self._r = p.disc_radius_px
        self._contrast = float(p.background_level - p.target_level)
        if p.noise_std > 0.0:
            self._noise, self._background_bank = _noise_bank(p.width, p.height, p.bank_frames, p.noise_std,
                                                             p.background_level)
        else:
            self._noise = None
            self._background_bank = np.full((1, p.height, p.width), p.background_level, dtype=np.uint8)

    # -- geometry -----------------------------------------------------------------------------------
    def project(self, camera_angle: ArrayLike, target_offset: ArrayLike = (0.0, 0.0)) -> tuple[float, float]:
        """Pinhole projection of the target's centre.

        Args:
            camera_angle: camera attitude [pan (yaw, +left), tilt (pitch, +nose down)], rad.
            target_offset: target direction [yaw, pitch] from straight ahead, rad.

        Returns:
            (u, v) of the target's centre, px; NaN when the target is behind the camera.
        """
        pan, tilt = (float(a) for a in np.asarray(camera_angle, dtype=float).reshape(2))
        oy, op = (float(a) for a in np.asarray(target_offset, dtype=float).reshape(2))
        # target = Rz(oy)·Ry(op)·(D, 0, 0); camera body = (Rz(pan)·Ry(tilt))ᵀ·target (x fwd, y left, z up)
        tx, ty, tz = math.cos(op) * math.cos(oy), math.cos(op) * math.sin(oy), -math.sin(op)
        cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
        wx, wy = cp * tx + sp * ty, -sp * tx + cp * ty                 # Rz(pan)ᵀ
        bx, by, bz = ct * wx - st * tz, wy, st * wx + ct * tz           # Ry(tilt)ᵀ
        if bx <= 0.0:
            return (math.nan, math.nan)
        f = self.params.focal_px
        return (self._cx - f * by / bx, self._cy - f * bz / bx)

    def camera_info_k(self) -> tuple[float, ...]:
        """Intrinsic matrix K, row-major, 9 values (f, c_x, c_y in px)."""
        f = float(self.params.focal_px)
        return (f, 0.0, self._cx, 0.0, f, self._cy, 0.0, 0.0, 1.0)

    # -- rendering ----------------------------------------------------------------------------------
    def render(self, camera_angle: ArrayLike, target_visible: bool = True,
               target_offset: ArrayLike = (0.0, 0.0)) -> np.ndarray:
        """Render a new mono8 image (see :meth:`render_into`)."""
        out = np.empty((self.params.height, self.params.width), dtype=np.uint8)
        self.render_into(out, camera_angle, target_visible, target_offset)
        return out

    def render_into(self, out: np.ndarray, camera_angle: ArrayLike, target_visible: bool = True,
                    target_offset: ArrayLike = (0.0, 0.0)) -> tuple[float, float]:
        """Render the image for a camera attitude into a caller's buffer.

        Args:
            out: uint8 array of shape (height, width), overwritten.
            camera_angle: camera attitude [pan, tilt], rad.
            target_visible: False = the target is occluded (only the screen and noise).
            target_offset: target direction [yaw, pitch], rad.

        Returns:
            (u, v) of the target's centre, px (NaN when behind the camera), without the position jitter.

        Raises:
            SceneError: ``out`` has the wrong shape or dtype.
        """
        p = self.params
        if out.shape != (p.height, p.width) or out.dtype != np.uint8:
            raise SceneError(f'out: uint8 array of shape {(p.height, p.width)} expected, got '
                             f'{out.dtype} {out.shape}')
        if self._noise is not None:
            picks = self._rng.integers((p.bank_frames, OFFSET_STEPS, OFFSET_STEPS, 2))
            k, oy, ox, mirror = (int(i) for i in picks)
            dy, dx = oy * OFFSET_STRIDE_PX, ox * OFFSET_STRIDE_PX
            sy = -1 if mirror else 1          # rows mirrored (columns would cost a slow strided copy)
            background = self._background_bank[k, ::sy][dy:dy + p.height, dx:dx + p.width]
            noise = self._noise[k, ::sy][dy:dy + p.height, dx:dx + p.width]
        else:
            background, noise = self._background_bank[0], None
        np.copyto(out, background)
        u, v = self.project(camera_angle, target_offset)
        if not target_visible or not (math.isfinite(u) and math.isfinite(v)):
            return (u, v)
        r = self._r
        if p.position_jitter_px > 0.0:
            du, dv = self._rng.normal(0.0, p.position_jitter_px, 2)
            uv = (u, v)
            u, v = u + float(du), v + float(dv)
        else:
            uv = (u, v)
        x0 = max(0, math.floor(u - r - 0.5))
        x1 = min(p.width, math.ceil(u + r + 0.5) + 1)
        y0 = max(0, math.floor(v - r - 0.5))
        y1 = min(p.height, math.ceil(v + r + 0.5) + 1)
        if x0 >= x1 or y0 >= y1:
            return uv
        value = p.background_level - self._contrast * disc_coverage(u, v, r, x0, x1, y0, y1)
        if noise is not None:
            value += noise[y0:y1, x0:x1]
        out[y0:y1, x0:x1] = np.clip(np.rint(value), 0, 255)
        return uv
