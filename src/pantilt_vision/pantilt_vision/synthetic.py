"""Synthetic renderings of known targets, for the tracker's tests and benchmark (ROS-free).

A dark disc or square on a bright screen at a known sub-pixel position, anti-aliased by supersampling
(each pixel's gray level is the screen level minus the covered fraction times the contrast), optional
Gaussian noise, and the byte layouts of ``sensor_msgs/Image`` encodings with padded rows.
Coordinates: pixel (u, v) = (column, row), the centre of pixel i at coordinate i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ['Screen', 'add_noise', 'encode', 'render_disc', 'render_square']


@dataclass(frozen=True)
class Screen:
    """Image size and gray levels of a rendering.

    Attributes:
        width: columns (px).
        height: rows (px).
        background_level: gray level of the screen (0–255).
        target_level: gray level of the target (0–255).
        supersample: samples per pixel along each axis for the covered fraction.
    """

    width: int = 640
    height: int = 480
    background_level: float = 235.0
    target_level: float = 20.0
    supersample: int = 16

    def __post_init__(self) -> None:
        """Check the fields.

        Raises:
            ValueError: ``'<field>: <reason>'``.
        """
        if self.width < 0 or self.height < 0:
            raise ValueError(f'width: size {self.width}x{self.height} is negative')
        if self.supersample < 1:
            raise ValueError(f'supersample: {self.supersample} below 1')


def _render(screen: Screen, inside, box: tuple[float, float, float, float]) -> np.ndarray:
    """Float gray image: background minus coverage × contrast, coverage sampled inside ``box``."""
    img = np.full((screen.height, screen.width), float(screen.background_level))
    x_lo, y_lo, x_hi, y_hi = box
    x0, y0 = max(0, int(np.floor(x_lo)) - 1), max(0, int(np.floor(y_lo)) - 1)
    x1, y1 = min(screen.width, int(np.ceil(x_hi)) + 2), min(screen.height, int(np.ceil(y_hi)) + 2)
    if x1 <= x0 or y1 <= y0:
        return img
    n = screen.supersample
    offsets = (np.arange(n) + 0.5) / n - 0.5
    ys = np.arange(y0, y1)[:, None, None, None] + offsets[None, None, :, None]
    xs = np.arange(x0, x1)[None, :, None, None] + offsets[None, None, None, :]
    coverage = inside(xs, ys).mean(axis=(2, 3))
    img[y0:y1, x0:x1] -= coverage * (screen.background_level - screen.target_level)
    return img


def _quantise(img: np.ndarray) -> np.ndarray:
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def render_disc(u: float, v: float, radius: float, screen: Screen | None = None) -> np.ndarray:
    """A disc of ``radius`` px centred at (u, v) px; uint8 (height, width)."""
    screen = screen or Screen()
    r2 = radius * radius
    box = (u - radius, v - radius, u + radius, v + radius)
    return _quantise(_render(screen, lambda x, y: (x - u) ** 2 + (y - v) ** 2 <= r2, box))


def render_square(u: float, v: float, side: float, screen: Screen | None = None) -> np.ndarray:
    """An axis-aligned square of ``side`` px centred at (u, v) px; uint8 (height, width)."""
    screen = screen or Screen()
    half = side / 2.0
    box = (u - half, v - half, u + half, v + half)
    return _quantise(_render(screen, lambda x, y: (np.abs(x - u) <= half) & (np.abs(y - v) <= half), box))


def add_noise(image: np.ndarray, std: float, seed: int = 0) -> np.ndarray:
    """``image`` plus white Gaussian noise of ``std`` gray levels, rounded and clipped to uint8."""
    rng = np.random.default_rng(seed)
    return _quantise(image.astype(np.float64) + rng.normal(0.0, std, image.shape))


def encode(image: np.ndarray, encoding: str, pad: int = 0, bigendian: bool = False) -> tuple[bytes, int]:
    """The ``data`` bytes and ``step`` of a gray image in ``encoding``, each row padded by ``pad`` bytes.

    ``bgr8``/``rgb8`` repeat the gray level in the three channels; ``mono16`` puts it in the high byte
    (level × 256 + 37). The padding bytes are 0xAB, so that a reader ignoring ``step`` sees garbage.

    Returns:
        (data, step).
    """
    h, w = image.shape
    if encoding in ('mono8', '8UC1'):
        rows = image.astype(np.uint8)
    elif encoding in ('bgr8', 'rgb8'):
        rows = np.repeat(image.astype(np.uint8)[:, :, None], 3, axis=2).reshape(h, w * 3)
    elif encoding in ('mono16', '16UC1'):
        wide = image.astype(np.uint16) * 256 + 37
        rows = wide.astype('>u2' if bigendian else '<u2').view(np.uint8).reshape(h, w * 2)
    else:
        raise ValueError(f'encoding: {encoding!r} not rendered here')
    padded = np.full((h, rows.shape[1] + pad), 0xAB, np.uint8)
    padded[:, :rows.shape[1]] = rows
    return padded.tobytes(), rows.shape[1] + pad
