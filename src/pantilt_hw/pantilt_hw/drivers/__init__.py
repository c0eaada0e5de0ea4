"""Backends of the hardware node behind one small interface (:class:`base.PanTiltDriver`)."""

from __future__ import annotations

from pantilt_hw.drivers.base import DriverError, DriverState, JointSample, PanTiltDriver

BACKENDS = ('sim',)

__all__ = ['BACKENDS', 'DriverError', 'DriverState', 'JointSample', 'PanTiltDriver']
