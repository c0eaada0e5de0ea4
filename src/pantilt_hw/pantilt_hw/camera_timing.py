"""When the simulated camera exposes, when its frames are delivered, and what the target does.

The paper's camera runs at 10 Hz and its image processing costs one sampling period (section 4): a
frame is exposed at its instant ``k/frame_rate_hz`` and delivered ``delay_frames`` frame periods later
(default 1), plus ``extra_delay_s`` and a uniform jitter in ``[0, jitter_s]``; the image carries the
exposure instant as its stamp. Occlusion windows hide the target; the target may move (a constant offset
plus a sinusoid per axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class CameraTimingError(ValueError):
    """An invalid camera timing or target-motion parameter."""


@dataclass(frozen=True)
class CameraTiming:
    """Timing of the simulated camera and the target's motion.

    Attributes:
        frame_rate_hz: exposures per second, Hz.
        delay_frames: delivery delay in frame periods (the paper's vision delay: 1).
        extra_delay_s: delay added to every frame, s.
        jitter_s: uniform random delay in [0, jitter_s] added per frame, s.
        occlusions: windows ``(start_s, end_s)`` during which the target is hidden, s.
        target_offset: constant target direction [yaw, pitch] from straight ahead, rad.
        target_motion_amplitude: amplitude of the target's sinusoidal motion [yaw, pitch], rad.
        target_motion_frequency_hz: frequency of that motion, Hz.
    """

    frame_rate_hz: float = 10.0
    delay_frames: int = 1
    extra_delay_s: float = 0.0
    jitter_s: float = 0.0
    occlusions: tuple[tuple[float, float], ...] = ()
    target_offset: tuple[float, float] = (0.0, 0.0)
    target_motion_amplitude: tuple[float, float] = (0.0, 0.0)
    target_motion_frequency_hz: float = 0.0

    def __post_init__(self) -> None:
        """Refuse impossible timings, naming the field."""
        if not (math.isfinite(self.frame_rate_hz) and 0.0 < self.frame_rate_hz <= 1000.0):
            raise CameraTimingError(f'frame_rate_hz: 0 < rate ≤ 1000 Hz expected, got {self.frame_rate_hz!r}')
        if not (isinstance(self.delay_frames, int) and 0 <= self.delay_frames <= 100):
            raise CameraTimingError(f'delay_frames: an integer 0..100 expected, got {self.delay_frames!r}')
        for name in ('extra_delay_s', 'jitter_s', 'target_motion_frequency_hz'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise CameraTimingError(f'{name}: a finite value ≥ 0 expected, got {value!r}')
        windows = []
        for window in self.occlusions:
            try:
                start, end = (float(v) for v in window)
            except (TypeError, ValueError):
                raise CameraTimingError(
                    f'occlusions: (start_s, end_s) pairs expected, got {window!r}') from None
            if not (math.isfinite(start) and math.isfinite(end) and start < end):
                raise CameraTimingError(f'occlusions: start < end (finite) expected, got {window!r}')
            windows.append((start, end))
        object.__setattr__(self, 'occlusions', tuple(windows))
        for name in ('target_offset', 'target_motion_amplitude'):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 2 or not all(math.isfinite(v) and abs(v) < 1.0 for v in value):
                raise CameraTimingError(f'{name}: two finite angles [yaw, pitch] below 1 rad expected, '
                                        f'got {getattr(self, name)!r}')
            object.__setattr__(self, name, value)

    @property
    def frame_period_s(self) -> float:
        """Time between exposures, s."""
        return 1.0 / self.frame_rate_hz

    def exposure_time(self, k: int) -> float:
        """Instant of exposure number ``k`` (from 0), s."""
        return k / self.frame_rate_hz

    def delivery_delay(self, rng: np.random.Generator) -> float:
        """Delay from exposure to delivery for one frame, s (draws the jitter from ``rng``)."""
        jitter = float(rng.uniform(0.0, self.jitter_s)) if self.jitter_s > 0.0 else 0.0
        return self.delay_frames / self.frame_rate_hz + self.extra_delay_s + jitter

    def target_visible(self, t: float) -> bool:
        """False while ``t`` (s) is inside an occlusion window [start, end)."""
        return not any(start <= t < end for start, end in self.occlusions)

    def target_offset_at(self, t: float) -> tuple[float, float]:
        """Target direction [yaw, pitch] at ``t`` (s), rad."""
        if self.target_motion_frequency_hz == 0.0 or self.target_motion_amplitude == (0.0, 0.0):
            return self.target_offset
        s = math.sin(2.0 * math.pi * self.target_motion_frequency_hz * t)
        return (self.target_offset[0] + self.target_motion_amplitude[0] * s,
                self.target_offset[1] + self.target_motion_amplitude[1] * s)
