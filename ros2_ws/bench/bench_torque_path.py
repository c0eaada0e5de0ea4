#!/usr/bin/env python3
"""How exactly the torque a host commands reaches the emulated servos through the bus (not a test).

Run from a sourced shell (``source ros2_ws/setup.bash``)::

    python ros2_ws/bench/bench_torque_path.py [--seconds 20] [--command-lsb 1.37] [--dither | --no-dither]
        [--answer-ms 1.5] [--json OUT]

Two emulated XM430-W350 on a pseudo-terminal (``pantilt_hw.emulator.EmulatedBus``, in this process); the
``dynamixel`` driver on it in a :class:`~pantilt_hw.device_loop.DeviceLoop` at 200 Hz, as the hardware node
runs it; a thread standing for the controller, answering each joint sample ``--answer-ms`` later with the
command (a constant ``--command-lsb`` Goal Current codes on pan, plus a 0.5 Hz tone of ``--tone-lsb``, so
that the dither's codes move as they do in the loop); and a thread standing for the servos' physics, taking
every 2 ms the mean current each servo drove (``EmulatedServo.take_mean_drive_lsb``, as the rig
emulator's physics does). Printed per window of ``--window-s``: the mean current applied minus the mean
commanded, in codes — the torque error the loop sees at low frequency, where the ASC's DC stiffness is
weakest (docs/hardware.md) — and its RMS over the windows.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from pantilt_hw.device_loop import DeviceLoop
from pantilt_hw.drivers.dynamixel import DynamixelDriver
from pantilt_hw.drivers.dynamixel_config import DynamixelConfig
from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.emulator import EmulatedBus, EmulatedServo
from pantilt_hw.safety import SafetyLayer, SafetyLimits

XM430 = ct.model_by_name('XM430-W350')
RATE_HZ = 200.0
PHYSICS_STEP_S = 0.002


class Log:
    def info(self, message: str) -> None:
        pass

    def warning(self, message: str) -> None:
        print('warning:', message, file=sys.stderr)

    def error(self, message: str) -> None:
        print('error:', message, file=sys.stderr)


class Controller:
    """Answers each joint sample ``delay_s`` later with the command of that instant (a thread)."""

    def __init__(self, loop: DeviceLoop, command, delay_s: float) -> None:
        self.loop, self.command, self.delay_s = loop, command, delay_s
        self.cond = threading.Condition()
        self.pending: list[float] = []
        self.stop = threading.Event()
        self.log: list[tuple[float, float]] = []          # (when submitted, pan torque N·m)
        self.thread = threading.Thread(target=self.run, daemon=True)

    def joint_state(self, stamp_ns: int, sample) -> None:
        with self.cond:
            self.pending.append(time.monotonic())
            self.cond.notify()

    def run(self) -> None:
        while not self.stop.is_set():
            with self.cond:
                if not self.cond.wait_for(lambda: self.pending or self.stop.is_set(), 0.1):
                    continue
                if self.stop.is_set():
                    return
                arrived = self.pending.pop(0)
            wait = arrived + self.delay_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            now = time.monotonic()
            torque = self.command(now)
            self.loop.submit([torque, 0.0])
            self.log.append((now, torque))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--window-s', type=float, default=2.0)
    ap.add_argument('--command-lsb', type=float, default=1.37, help='mean command, Goal Current codes')
    ap.add_argument('--tone-lsb', type=float, default=0.6, help='amplitude of a 0.5 Hz tone on it, codes')
    ap.add_argument('--answer-ms', type=float, default=1.5, help="the controller's answer delay, ms")
    ap.add_argument('--dither', action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument('--hold-ms', type=float, default=0.0, help="the dither's shortest hold of a code, ms")
    ap.add_argument('--gil-load-ms', type=float, default=0.0,
                    help='a thread holding the GIL this long every 10 ms (pure Python work), as the rig '
                         "emulator's rendering and publishing compete with its bus thread")
    ap.add_argument('--json', type=Path)
    args = ap.parse_args(argv)

    lsb_nm = XM430.torque_constant_nm_per_a * XM430.current_lsb_a
    servos = [EmulatedServo(1, return_delay=0), EmulatedServo(2, return_delay=0)]
    for servo in servos:
        servo.set_present(2048, 0, 0)
    applied: list[tuple[float, float]] = []           # (end of the physics step, mean pan current, codes)
    with tempfile.TemporaryDirectory() as tmp, EmulatedBus(servos, link=Path(tmp) / 'bus') as bus:
        config = DynamixelConfig(port=bus.port_name, zero_offset_rad=(math.pi, math.pi), return_delay_us=0)
        limits = SafetyLimits(torque_limit=(1.0, 1.0), position_min=(-3.0, -3.0), position_max=(3.0, 3.0),
                              command_timeout_s=1.0)
        driver = DynamixelDriver(config, limits, clock=time.time)
        t0 = time.monotonic()

        def command(now: float) -> float:
            return lsb_nm * (args.command_lsb + args.tone_lsb * math.sin(2 * math.pi * 0.5 * (now - t0)))

        holder: dict[str, Controller] = {}

        class Outputs:
            def joint_state(self, stamp_ns: int, sample) -> None:
                holder['c'].joint_state(stamp_ns, sample)

        loop = DeviceLoop(driver, SafetyLayer(limits), RATE_HZ, Outputs(), Log(), clock=time.time,
                          torque_dither=args.dither, torque_dither_hold_s=args.hold_ms * 1e-3)
        controller = holder['c'] = Controller(loop, command, args.answer_ms * 1e-3)
        stop = threading.Event()

        def physics() -> None:
            servos[0].take_mean_drive_lsb()
            next_t = time.monotonic() + PHYSICS_STEP_S
            while not stop.is_set():
                time.sleep(max(0.0, next_t - time.monotonic()))
                applied.append((next_t, servos[0].take_mean_drive_lsb(next_t)))
                next_t += PHYSICS_STEP_S

        def gil_load() -> None:
            while not stop.is_set():
                end_busy = time.perf_counter() + args.gil_load_ms * 1e-3
                while time.perf_counter() < end_busy:
                    pass
                time.sleep(0.010)

        physics_thread = threading.Thread(target=physics, daemon=True)
        if args.gil_load_ms > 0.0:
            threading.Thread(target=gil_load, daemon=True).start()
        loop.start()
        loop.enable()
        controller.thread.start()
        physics_thread.start()
        time.sleep(1.0)
        start = time.monotonic()
        time.sleep(args.seconds)
        end = time.monotonic()
        stop.set()
        controller.stop.set()
        loop.stop()
        physics_thread.join()
        controller.thread.join()
        diag = loop.diagnostics()

    steps = np.array(applied)
    cmd = np.array(controller.log)
    rows = []
    for a in np.arange(start, end - args.window_s + 1e-9, args.window_s):
        b = a + args.window_s
        sel = (steps[:, 0] > a + PHYSICS_STEP_S) & (steps[:, 0] <= b)
        mean_applied = steps[sel, 1].mean()
        # the command as a function of time, held from each submission (the commanded torque, in codes)
        times = np.r_[a, cmd[(cmd[:, 0] > a) & (cmd[:, 0] < b), 0], b]
        held = np.r_[cmd[cmd[:, 0] <= a, 1][-1:], cmd[(cmd[:, 0] > a) & (cmd[:, 0] < b), 1]]
        mean_cmd = float((held * np.diff(times)).sum() / args.window_s) / lsb_nm
        rows.append(mean_applied - mean_cmd)
    rows = np.array(rows)
    load = os.getloadavg()[0]
    print(f'dither {"on" if args.dither else "off"} (hold {args.hold_ms} ms), answer {args.answer_ms} ms, '
          f'command '
          f'{args.command_lsb} ± {args.tone_lsb} codes, {len(rows)} windows of {args.window_s} s, '
          f'load {load:.2f}')
    print('applied − commanded per window (codes): ' + ' '.join(f'{v:+.4f}' for v in rows))
    print(f'mean {rows.mean():+.4f} codes, RMS {math.sqrt(float((rows ** 2).mean())):.4f} codes '
          f'({1e3 * lsb_nm * math.sqrt(float((rows ** 2).mean())):.4f} mN·m); writes at once '
          f'{diag["commands_written_at_once"]}, cycles {diag["joint_states_published"]}')
    if args.json:
        args.json.write_text(json.dumps({'dither': args.dither, 'hold_ms': args.hold_ms,
                                         'gil_load_ms': args.gil_load_ms, 'answer_ms': args.answer_ms,
                                         'window_s': args.window_s, 'error_codes': rows.tolist(),
                                         'rms_codes': math.sqrt(float((rows ** 2).mean())),
                                         'load': load}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
