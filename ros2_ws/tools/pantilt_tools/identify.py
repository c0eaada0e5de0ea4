"""Identify the feedback AVC's secondary path in the in-process simulator and save the model file.

The secondary path runs from the joint-angle reference the AVC sends once per frame to the pointing error the
camera measures (inner PD position loop, joints, motor lag, D/A, camera delay and the frame timing). The tool
runs the closed loop of :mod:`pantilt_tools.experiment.harness` with no base motion and a PRBS on the
reference of each axis (independent sequences), fits an ARX model per axis (:func:`pantilt_control.sysid.
identify`: delay detected, orders by AIC/FPE/MDL), prints the report, and writes the YAML file the
controller node loads (``model_file``), refusing unstable or badly fitting models.

``pantilt identify`` calls :func:`main`; experiment code calls :func:`identify_secondary_path`.
Live identification through the running hardware node is the ``identify`` node of pantilt_control.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pantilt_control.inner_loop import InnerLoopParameters, InnerPositionLoop
from pantilt_control.sysid import (
    CRITERIA,
    ArxModel,
    IdentificationResult,
    SysIdError,
    identify,
    save_secondary_path,
    two_axis_prbs,
)
from pantilt_hw.plant import RigParameters
from pantilt_tools.experiment.harness import LoopConfig, simulate
from stewart_disturbance.waveforms import BaseMotion


class ExcitationController:
    """An AxisController that plays a PRBS on the inner loop's joint-angle reference and records the frames.

    Args:
        excitation: reference per frame [pan, tilt] (rad), shape (n, 2); held at its last row afterwards.
        inner: gains of the inner position loop (the same as the AVC's).
    """

    def __init__(self, excitation: np.ndarray, inner: InnerLoopParameters | None = None) -> None:
        """Keep the sequence."""
        self.excitation = np.asarray(excitation, dtype=float).reshape(-1, 2)
        self.inner = InnerPositionLoop(inner)
        self.reset()

    def reset(self) -> None:
        """Restart the sequence and the records."""
        self.inner.reset()
        self.k = 0
        self.frame_t: list[float] = []
        self.u: list[np.ndarray] = []
        self.e: list[np.ndarray] = []
        self.estimates: dict[str, np.ndarray] = {'u': np.zeros(2)}

    def update(self, t: float, error: np.ndarray, joint_angle: np.ndarray, found: bool) -> np.ndarray:
        """Record the error of this frame and apply the next reference; returns the torque (N·m)."""
        del joint_angle
        u = self.excitation[min(self.k, len(self.excitation) - 1)]
        self.k += 1
        period = t - self.frame_t[-1] if self.frame_t else None
        self.frame_t.append(t)
        self.e.append(np.asarray(error, dtype=float) if found else np.full(2, np.nan))
        self.u.append(u.copy())
        self.inner.set_reference(u, period)
        self.estimates = {'u': u.copy()}
        return self.inner.command_last()

    def inner_command(self, t: float, joint_angle: np.ndarray, joint_rate: np.ndarray) -> np.ndarray:
        """Inner-loop torque, N·m."""
        return self.inner.command(joint_angle, joint_rate, t)


@dataclass(frozen=True)
class SecondaryPathIdentification:
    """The outcome of :func:`identify_secondary_path`: per axis [pan, tilt] the identification result."""

    results: tuple[IdentificationResult, IdentificationResult]
    frame_rate_hz: float
    command: str

    @property
    def models(self) -> tuple[ArxModel, ArxModel]:
        """The two models."""
        return self.results[0].model, self.results[1].model

    def report(self) -> str:
        """Both axes' reports."""
        return '\n'.join(f'{name}: {r.report()}' for name, r in zip(('pan', 'tilt'), self.results))


def identify_secondary_path(
    *,
    frame_rate_hz: float = 10.0,
    delay_frames: int = 1,
    joint_state_rate_hz: float = 100.0,
    rig: RigParameters | None = None,
    inner: InnerLoopParameters | None = None,
    duration_s: float = 150.0,
    amplitude_rad: float = 0.01,
    hold: int | None = None,
    criterion: str = 'mdl',
    na_max: int = 6,
    nb_max: int = 6,
    render: bool = False,
    angle_noise_rad: float = 6e-5,
    seed: int = 0,
    command: str = '',
) -> SecondaryPathIdentification:
    """Excite the secondary path of both axes in the harness and fit an ARX model per axis.

    Args:
        frame_rate_hz: vision rate = the model's sample rate, Hz.
        delay_frames: vision delay, frames.
        joint_state_rate_hz: inner-loop rate, Hz.
        rig: the rig (default: the reference rig).
        inner: inner-loop gains (default: the AVC's defaults).
        duration_s: length of the excitation, s.
        amplitude_rad: PRBS level on the joint-angle reference, rad.
        hold: frames per PRBS bit (default: one per 0.05 s, at least 1).
        criterion: order criterion ('aic', 'fpe', 'mdl').
        na_max: largest A order tried.
        nb_max: largest number of B coefficients tried.
        render: render images and run the tracker (slower); False: exact angles plus noise.
        angle_noise_rad: measurement noise when ``render`` is False, rad.
        seed: seed of the run.
        command: the command line recorded in the model's ``method``.

    Returns:
        The identification (not yet checked or saved).

    Raises:
        SysIdError: the data cannot be fitted.
    """
    rig = rig or RigParameters()
    hold = hold if hold is not None else max(1, round(frame_rate_hz / 20.0))
    n = math.floor(duration_s * frame_rate_hz) + 1
    excitation = two_axis_prbs(n, amplitude_rad, hold=hold, seed=seed)
    controller = ExcitationController(excitation, inner)
    config = LoopConfig(
        rig=rig, frame_rate_hz=frame_rate_hz, delay_frames=delay_frames,
        joint_state_rate_hz=joint_state_rate_hz, off_s=0.0, on_s=duration_s, render=render,
        angle_noise_rad=angle_noise_rad, seed=seed,
    )
    trace = simulate(config, BaseMotion.from_config({}), controller, stop_on_divergence=True)
    if trace.diverged:
        raise SysIdError(f'the excited loop diverged at {trace.diverged_at_s} s: lower the amplitude')
    u = np.asarray(controller.u)
    e = np.asarray(controller.e)
    ok = np.all(np.isfinite(e), axis=1)
    if not np.all(ok):
        raise SysIdError(
            f'{np.count_nonzero(~ok)} frames without the target: identification needs every frame')
    method = (
        f'in-process harness, PRBS ±{amplitude_rad:g} rad on the joint-angle reference (hold {hold}, '
        f'{duration_s:g} s), frame rate {frame_rate_hz:g} Hz, delay {delay_frames} frame(s), '
        f'inner loop kp={controller.inner.params.kp:g} kd={controller.inner.params.kd:g} '
        f'interpolation={controller.inner.params.interpolation}, '
        f'render={render}, seed {seed}'
    )
    if command:
        method += f'; command: {command}'
    results = tuple(
        identify(u[:, k], e[:, k], frame_rate_hz, na_max=na_max, nb_max=nb_max, criterion=criterion,
                 method=method)
        for k in range(2)
    )
    return SecondaryPathIdentification(results=results, frame_rate_hz=frame_rate_hz, command=command)


def default_output(frame_rate_hz: float) -> Path:
    """``ros2_ws/config/avc_secondary_path_<rate>hz.yaml``."""
    return Path(__file__).resolve().parents[2] / 'config' / f'avc_secondary_path_{frame_rate_hz:g}hz.yaml'


def main(argv: Sequence[str] | None = None) -> int:
    """``pantilt identify``: identify in the simulator, report, save the model file.

    Returns:
        0 on success, 1 when the model is refused or the data cannot be fitted, 2 on bad arguments.
    """
    parser = argparse.ArgumentParser(prog='pantilt identify', description=__doc__.splitlines()[0])
    parser.add_argument('--frame-rate', type=float, default=10.0, help='vision rate, Hz (default 10)')
    parser.add_argument('--delay-frames', type=int, default=1, help='vision delay, frames (default 1)')
    parser.add_argument('--joint-state-rate', type=float, default=100.0, help='inner-loop rate, Hz')
    parser.add_argument('--duration', type=float, default=150.0, help='excitation length, s (default 150)')
    parser.add_argument('--amplitude', type=float, default=0.01, help='PRBS level, rad (default 0.01)')
    parser.add_argument('--hold', type=int, default=None, help="frames per PRBS bit (default: 0.05 s)")
    parser.add_argument('--criterion', choices=CRITERIA, default='mdl', help='order criterion (default mdl)')
    parser.add_argument('--kp', type=float, default=None, help='inner-loop K_p, 1/s² (default: the AVC’s)')
    parser.add_argument('--kd', type=float, default=None, help='inner-loop K_d, 1/s (default: the AVC’s)')
    parser.add_argument('--render', action='store_true', help='render images and run the tracker')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--min-fit', type=float, default=80.0, help='refuse a validation fit below this, %%')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='model file (default ros2_ws/config/avc_secondary_path_<rate>hz.yaml)')
    parser.add_argument('--force', action='store_true', help='overwrite an existing model file')
    parser.add_argument('--dry-run', action='store_true', help='report only, write nothing')
    args = parser.parse_args(argv)
    words = argv if argv is not None else sys.argv[1:]
    command = 'pantilt identify ' + ' '.join(shlex.quote(a) for a in words)
    try:
        defaults = InnerLoopParameters()
        inner = InnerLoopParameters(kp=args.kp if args.kp is not None else defaults.kp,
                                    kd=args.kd if args.kd is not None else defaults.kd)
        ident = identify_secondary_path(
            frame_rate_hz=args.frame_rate, delay_frames=args.delay_frames,
            joint_state_rate_hz=args.joint_state_rate, inner=inner, duration_s=args.duration,
            amplitude_rad=args.amplitude, hold=args.hold, criterion=args.criterion, render=args.render,
            seed=args.seed, command=command.strip(),
        )
    except ValueError as exc:
        print(f'pantilt identify: {exc}', file=sys.stderr)
        return 1
    print(ident.report())
    if args.dry_run:
        return 0
    output = args.output or default_output(args.frame_rate)
    try:
        save_secondary_path(output, ident.models, overwrite=args.force, min_fit_percent=args.min_fit,
                            header=f'Secondary path of the feedback AVC (pan, tilt), made by:\n'
                                   f'  {command.strip()}')
    except SysIdError as exc:
        print(f'pantilt identify: not saved: {exc}', file=sys.stderr)
        return 1
    print(f'saved {output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
