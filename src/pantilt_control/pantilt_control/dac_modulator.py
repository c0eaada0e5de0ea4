"""The ASC's D/A modulator: the error-feedback requantiser on a D/A converter's grid, ROS-free.

Not the ASC's own: any law that hands out a torque between two joint-state samples can run it. The ASC does
(``dac_bits`` > 0), so that the codes it writes average to the torque it wants. The law itself is
:class:`pantilt_runtime.requantiser.ErrorFeedbackRequantiser`, shared with the hardware node's torque
dither (``pantilt_hw.torque_dither``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pantilt_runtime.requantiser import ErrorFeedbackRequantiser

__all__ = ['DacModulator', 'DacModulatorError']


class DacModulatorError(ValueError):
    """An invalid D/A resolution."""


class DacModulator(ErrorFeedbackRequantiser):
    """The requantiser on the grid of a ``bits``-bit D/A converter spanning ±``full_scale``.

    Args:
        bits: D/A resolution, bits (≥ 1).
        full_scale: full scale per axis, N·m (codes span ±full_scale like the hardware's converter:
            −2^(bits−1) … 2^(bits−1) − 1).
    """

    def __init__(self, bits: int, full_scale: ArrayLike) -> None:
        """Set up the grid."""
        if bits < 1:
            raise DacModulatorError(f'dac_bits: must be >= 1 for a modulator, got {bits}')
        self.full_scale = np.asarray(full_scale, dtype=float)
        super().__init__(2.0 * self.full_scale / 2**bits, -(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
