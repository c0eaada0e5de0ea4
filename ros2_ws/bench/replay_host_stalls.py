#!/usr/bin/env python3
"""Replay a HIL run's host stalls in the in-process harness: what the hardware node's lateness costs.

Run from a sourced shell (``source ros2_ws/setup.bash``)::

    python ros2_ws/bench/replay_host_stalls.py SCENARIO.yaml BAG [--min-gap-ms 7]

``BAG`` is a bag of a ``pantilt experiment S.yaml --graph --bag BAG`` run through the emulated bus. Every
gap of more than ``--min-gap-ms`` between two ``/pantilt/joint_states`` stamps (the drive loop's cycles,
stamped at their reads) is a stall of the host's torque path: from 0.5 ms after the first sample to the
second, nothing is written and the servos hold the code before (the harness's torque dither is not called
meanwhile, so it accounts the whole hold at the next write, as the drive loop's does). The scenario then
runs in-process with those stalls (times from the bag's first ``/sim/ground_truth`` stamp, which is the
run's start within a few 0.1 s) and without, and both scores are printed. The harness's plant and dither
are subclassed here for the replay only: the harness itself has no stall model.
"""

from __future__ import annotations

import argparse

import numpy as np

import pantilt_tools.experiment.harness as harness
from pantilt_tools.bags.reading import read_bag
from pantilt_tools.experiment.runner import run_in_process
from pantilt_tools.experiment.scenario import load_scenario


def stall_windows(bag: str, min_gap_s: float) -> np.ndarray:
    """(start, end) of each stall, s from the run's start."""
    t0 = None
    stamps = []
    for topic, _, _, msg in read_bag(bag, ['/sim/ground_truth', '/pantilt/joint_states']):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if topic == '/sim/ground_truth':
            t0 = stamp if t0 is None else t0
        else:
            stamps.append(stamp)
    if t0 is None or len(stamps) < 2:
        raise SystemExit(f'{bag}: no /sim/ground_truth or too few /pantilt/joint_states')
    t = np.asarray(stamps) - t0
    gaps = np.where(np.diff(t) > min_gap_s)[0]
    return np.c_[t[gaps] + 0.0005, t[gaps + 1]]


def run(scenario_path: str, windows: np.ndarray) -> dict[str, float]:
    """In-process scores (dB per axis) with the torque path stalled in ``windows``."""

    def stalled(now: float) -> bool:
        return bool(len(windows)) and bool(np.any((windows[:, 0] <= now) & (now < windows[:, 1])))

    class StalledDither(harness.TorqueDither):
        def output(self, now, wanted, periodic):
            return self._out.copy() if stalled(now) else super().output(now, wanted, periodic)

    class StalledPlant(harness.PanTiltPlant):
        _t = 0.0
        _held = None

        def advance(self, dt):
            self._t += dt
            return super().advance(dt)

        def set_torque_command(self, torque):
            if stalled(self._t) and self._held is not None:
                return super().set_torque_command(self._held)
            self._held = np.asarray(torque, dtype=float).copy()
            return super().set_torque_command(torque)

    saved = harness.TorqueDither, harness.PanTiltPlant
    harness.TorqueDither, harness.PanTiltPlant = StalledDither, StalledPlant
    try:
        result = run_in_process(load_scenario(scenario_path))
    finally:
        harness.TorqueDither, harness.PanTiltPlant = saved
    return {name: axis.attenuation_db for name, axis in result.score.axes.items() if axis.excited}


def main() -> None:
    """Parse the options, replay, print."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('scenario')
    ap.add_argument('bag')
    ap.add_argument('--min-gap-ms', type=float, default=7.0, help='a longer gap between cycles is a stall')
    args = ap.parse_args()
    windows = stall_windows(args.bag, args.min_gap_ms * 1e-3)
    total = float((windows[:, 1] - windows[:, 0]).sum()) if len(windows) else 0.0
    clean = run(args.scenario, np.zeros((0, 2)))
    replay = run(args.scenario, windows)
    print(f'{len(windows)} stalls of > {args.min_gap_ms:g} ms, {total:.2f} s in all')
    for name in clean:
        print(f'  {name}: {clean[name]:.2f} dB without, {replay[name]:.2f} dB with the stalls')


if __name__ == '__main__':
    main()
