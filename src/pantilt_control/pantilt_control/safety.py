"""ROS-free helpers of the controller node: the joint-state buffer, input staleness, message validation.

The control law runs once per vision sample on the sample's own capture stamp, and needs the joint angle at
that instant (the base angle is θ = x̃ − q); the joint states arrive at their own, faster rate and are
buffered here and interpolated at the image stamp. Inputs older than a timeout are stale: the node then
freezes adaptation and puts its output in the safe state.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

N_AXES = 2


class InputCheck(enum.IntEnum):
    """Verdict on one vision sample."""

    VALID = 0      #: finite angles: run the law
    LOST = 1       #: x = y = NaN, the tracker's "target lost at this stamp" (docs/architecture.md)
    MALFORMED = 2  #: any other non-finite value: drop and count


def classify_angles(x: float, y: float) -> InputCheck:
    """Classify the (x, y) of a ``/vision/target_angles`` message (rad)."""
    if math.isfinite(x) and math.isfinite(y):
        return InputCheck.VALID
    if math.isnan(x) and math.isnan(y):
        return InputCheck.LOST
    return InputCheck.MALFORMED


@dataclass(frozen=True)
class JointSample:
    """One joint-state sample: stamp (s), angle [pan, tilt] (rad), rate [pan, tilt] (rad/s)."""

    t: float
    angle: np.ndarray
    rate: np.ndarray


class JointStateBuffer:
    """The recent joint states, interpolated at image stamps.

    Args:
        horizon_s: samples older than this behind the newest are forgotten, s.
    """

    def __init__(self, horizon_s: float = 2.0) -> None:
        """Start empty."""
        if not (horizon_s > 0.0 and math.isfinite(horizon_s)):
            raise ValueError(f'horizon_s: positive finite value expected, got {horizon_s!r}')
        self.horizon_s = horizon_s
        self._samples: deque[JointSample] = deque()

    def clear(self) -> None:
        """Forget every sample."""
        self._samples.clear()

    def __len__(self) -> int:
        """Number of samples held."""
        return len(self._samples)

    @property
    def latest(self) -> JointSample | None:
        """The newest sample, or None."""
        return self._samples[-1] if self._samples else None

    def add(self, t: float, angle: np.ndarray, rate: np.ndarray) -> bool:
        """Append a sample; refuse one that is not newer than the newest (returns False).

        Args:
            t: stamp, s.
            angle: joint angle [pan, tilt], rad (finite).
            rate: joint rate [pan, tilt], rad/s (finite).
        """
        if self._samples and t <= self._samples[-1].t:
            return False
        self._samples.append(JointSample(float(t), np.asarray(angle, dtype=float).copy(),
                                         np.asarray(rate, dtype=float).copy()))
        while self._samples and self._samples[0].t < t - self.horizon_s:
            self._samples.popleft()
        return True

    def angle_at(self, t: float, max_extrapolation_s: float = 0.05) -> np.ndarray | None:
        """The joint angle at stamp ``t`` (rad): linear interpolation between the neighbouring samples.

        Outside the buffer the nearest sample is used if it is within ``max_extrapolation_s``; otherwise
        (or with an empty buffer) None.
        """
        if not self._samples:
            return None
        first, last = self._samples[0], self._samples[-1]
        if t >= last.t:
            return last.angle.copy() if t - last.t <= max_extrapolation_s else None
        if t <= first.t:
            return first.angle.copy() if first.t - t <= max_extrapolation_s else None
        # binary search over the deque (random access is O(n) in a deque, but the buffer is short)
        samples = self._samples
        lo, hi = 0, len(samples) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if samples[mid].t <= t:
                lo = mid
            else:
                hi = mid
        a, b = samples[lo], samples[hi]
        frac = (t - a.t) / (b.t - a.t)
        return a.angle + frac * (b.angle - a.angle)


def is_stale(last_receipt_s: float | None, now_s: float, timeout_s: float) -> bool:
    """True when an input never arrived or arrived more than ``timeout_s`` before ``now_s`` (s)."""
    return last_receipt_s is None or now_s - last_receipt_s > timeout_s
