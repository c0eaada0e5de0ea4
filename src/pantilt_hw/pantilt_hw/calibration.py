"""Camera calibration files in the ROS ``camera_calibration`` YAML format.

The format (written by ``camera_calibration``, read by ``camera_info_manager``)::

    image_width: 640
    image_height: 480
    camera_name: cam
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, t1, t2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}
    projection_matrix: {rows: 3, cols: 4, data: [...]}

Pixels and focal lengths are in px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

IDENTITY_3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


class CalibrationError(ValueError):
    """A calibration file that cannot be read or is not in the camera_calibration format."""


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics of a camera.

    Attributes:
        width: image width, px.
        height: image height, px.
        k: camera matrix, row-major 3×3 (f and principal point in px).
        distortion_model: e.g. ``plumb_bob``.
        d: distortion coefficients.
        r: rectification matrix, row-major 3×3.
        p: projection matrix, row-major 3×4.
        camera_name: name in the file ('' if none).
    """

    width: int
    height: int
    k: tuple[float, ...]
    distortion_model: str = 'plumb_bob'
    d: tuple[float, ...] = ()
    r: tuple[float, ...] = IDENTITY_3
    p: tuple[float, ...] = ()
    camera_name: str = ''

    def __post_init__(self) -> None:
        """Check the sizes and values."""
        if not (isinstance(self.width, int) and isinstance(self.height, int) and self.width > 0
                and self.height > 0):
            raise CalibrationError(f'image_width/image_height: positive integers expected, got '
                                   f'{self.width!r}, {self.height!r}')
        for name, size in (('k', 9), ('r', 9), ('p', 12)):
            value = tuple(float(v) for v in getattr(self, name))
            if name == 'p' and not value:
                value = (self.k[0], self.k[1], self.k[2], 0.0, self.k[3], self.k[4], self.k[5], 0.0,
                         self.k[6], self.k[7], self.k[8], 0.0)
            if len(value) != size or not all(math.isfinite(v) for v in value):
                raise CalibrationError(f'{name}: {size} finite values expected, got {len(value)}')
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'd', tuple(float(v) for v in self.d))
        if self.k[0] <= 0.0 or self.k[4] <= 0.0:
            raise CalibrationError(
                f'camera_matrix: positive focal lengths expected, got {self.k[0]}, {self.k[4]}')

    @classmethod
    def pinhole(cls, width: int, height: int, focal_px: float) -> CameraCalibration:
        """An ideal pinhole camera with its principal point at the image centre."""
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        return cls(width=width, height=height, k=(focal_px, 0.0, cx, 0.0, focal_px, cy, 0.0, 0.0, 1.0),
                   d=(0.0,) * 5)


def _matrix(doc: dict[str, Any], key: str, rows: int, cols: int, required: bool) -> tuple[float, ...] | None:
    node = doc.get(key)
    if node is None:
        if required:
            raise CalibrationError(f'{key}: missing')
        return None
    if not isinstance(node, dict) or 'data' not in node:
        raise CalibrationError(f'{key}: a mapping with rows, cols, data expected')
    r, c, data = node.get('rows', rows), node.get('cols', cols), node['data']
    if key != 'distortion_coefficients' and (r, c) != (rows, cols):
        raise CalibrationError(f'{key}: {rows}×{cols} expected, got {r}×{c}')
    try:
        values = tuple(float(v) for v in data)
    except (TypeError, ValueError):
        raise CalibrationError(f'{key}: numbers expected in data') from None
    if key != 'distortion_coefficients' and len(values) != rows * cols:
        raise CalibrationError(f'{key}: {rows * cols} values expected, got {len(values)}')
    return values


def load_calibration(path: str | Path) -> CameraCalibration:
    """Read a camera_calibration YAML file.

    Raises:
        CalibrationError: the file is missing, not YAML, or not in the format.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CalibrationError(f'{path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise CalibrationError(f'{path}: not YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise CalibrationError(f'{path}: a mapping expected')
    try:
        k = _matrix(doc, 'camera_matrix', 3, 3, True)
        d = _matrix(doc, 'distortion_coefficients', 1, 5, False) or ()
        r = _matrix(doc, 'rectification_matrix', 3, 3, False) or IDENTITY_3
        p = _matrix(doc, 'projection_matrix', 3, 4, False) or ()
        return CameraCalibration(width=doc.get('image_width'), height=doc.get('image_height'), k=k,
                                 distortion_model=str(doc.get('distortion_model', 'plumb_bob')), d=d, r=r,
                                 p=p, camera_name=str(doc.get('camera_name', '')))
    except CalibrationError as exc:
        raise CalibrationError(f'{path}: {exc}') from None
