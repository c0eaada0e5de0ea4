"""Run a scenario in one process (the harness) and score it; the result as JSON.

The harness inputs are built from the scenario with the classes the nodes use: ``LoopConfig`` over
``RigParameters`` and ``CameraParameters``, the disturbance node's ``BaseMotion``, the tracker's
``CentroidTracker`` and the controller node's control law (:mod:`pantilt_tools.experiment.controllers`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pantilt_tools.experiment.controllers import make_controller, make_tracker
from pantilt_tools.experiment.harness import LoopConfig, Trace, simulate
from pantilt_tools.experiment.metrics import AXIS_NAMES, Record, Score, score
from pantilt_tools.experiment.scenario import Scenario


@dataclass
class RunResult:
    """One scored run.

    Attributes:
        scenario: what ran.
        mode: ``in-process`` or ``graph``.
        score: its scores.
        record: its arrays (for figures).
        wall_time_s: wall-clock time the run took, s.
        diagnostics: graph mode: the last /diagnostics values of each node (lock-step misses, drops, …).
    """

    scenario: Scenario
    mode: str
    score: Score
    record: Record
    wall_time_s: float
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The JSON document of the run (angles in degrees, attenuations in dB)."""
        s = self.scenario
        warnings = run_warnings(self)
        return {
            'name': s.name,
            'source': s.source,
            'mode': self.mode,
            'controller': s.controller.type,
            'preset': s.controller.preset,
            'seed': s.seed,
            'camera_rate_hz': s.camera.rate_hz,
            'phases': {'off_s': s.phases.off_s, 'on_s': s.phases.on_s, 'window_s': s.phases.window_s},
            **self.score.to_json(),
            'wall_time_s': round(self.wall_time_s, 3),
            **({'warnings': warnings} if warnings else {}),
            **({'diagnostics': self.diagnostics} if self.diagnostics else {}),
        }

    def write_json(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path`` (parents created)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=2) + '\n', encoding='utf-8')


def loop_config(scenario: Scenario) -> LoopConfig:
    """The harness's LoopConfig for ``scenario``."""
    camera = scenario.camera
    return LoopConfig(
        rig=scenario.rig,
        camera=camera.parameters,
        frame_rate_hz=camera.rate_hz,
        delay_frames=camera.delay_frames,
        joint_state_rate_hz=scenario.joint_state_rate_hz,
        torque_dither=scenario.torque_dither,
        torque_dither_hold_s=scenario.torque_dither_hold_s,
        off_s=scenario.phases.off_s,
        on_s=scenario.phases.on_s,
        occlusions=camera.occlusions,
        render=camera.render,
        angle_noise_rad=camera.angle_noise_rad,
        image_sign=camera.image_sign,
        seed=scenario.seed,
        target=scenario.target_motion() if scenario.target else None,
    )


def excited_axes(scenario: Scenario) -> tuple[bool, bool]:
    """Per axis [yaw, pitch], whether the base moves it (directly; the c_d coupling is not counted)."""
    return tuple(scenario.disturbance.moves(name) for name in AXIS_NAMES)  # type: ignore[return-value]


def record_from_trace(trace: Trace) -> Record:
    """The harness's trace as the metrics' Record."""
    end = float(trace.t[-1]) if trace.t.size else 0.0
    return Record(
        t=trace.t,
        true_error=trace.camera_angle - trace.target_angle,
        frame_t=trace.frame_t,
        measured=trace.error,
        found=trace.found,
        control_on_s=trace.control_on_s,
        saturated_fraction=np.asarray(trace.saturated_fraction, dtype=float),
        diverged=trace.diverged,
        estimates=dict(trace.estimates),
        estimate_t=trace.frame_t,
        end_s=end,
        joint_angle=trace.joint_angle,
    )


def score_record(scenario: Scenario, record: Record) -> Score:
    """Score ``record`` with the windows of ``scenario``."""
    return score(
        record,
        scenario.phases.off_window,
        scenario.phases.on_window,
        1.0 / scenario.camera.rate_hz,
        excited_axes(scenario),
    )


def run_in_process(scenario: Scenario) -> RunResult:
    """Run ``scenario`` through the in-process harness and score it.

    A divergent run stops early and is reported with ``diverged`` set (it is a result, not an error).
    """
    start = time.perf_counter()
    controller = make_controller(scenario)
    tracker = make_tracker(scenario) if scenario.camera.render else None
    trace = simulate(loop_config(scenario), scenario.disturbance.base_motion(), controller, tracker)
    record = record_from_trace(trace)
    result_score = score_record(scenario, record)
    return RunResult(scenario, 'in-process', result_score, record, time.perf_counter() - start)


def run_warnings(result: RunResult) -> list[str]:
    """What the nodes reported that makes the score not the controller's alone (graph runs): their faults.

    A hardware node that faulted (a bus fault, a tripped Bus Watchdog) turned the torque off and drove no
    more until a new activate, so part of the scored window ran with the motors off; a disturbance node's
    fault (a leg limit) stopped the base.
    """
    out = []
    for name, values in result.diagnostics.items():
        try:
            faults = int(values.get('faults', '0'))
        except ValueError:
            continue
        if faults > 0:
            node = name.split(':')[0]
            last = values.get('last_fault', 'none')
            state = ', not active at the end' if values.get('active') == 'False' else ''
            cost = ': the score includes time with the motors off' if node == 'hardware' else ''
            out.append(f'{node}: {faults} fault(s) during the run{state} (last: {last}){cost}')
    return out


def format_result(result: RunResult) -> str:
    """A few lines a person reads at a glance: per axis RMS off, on, attenuation."""
    s = result.scenario
    lines = [
        f'{s.name}: {s.controller.type} ({s.controller.preset}), {result.mode}, '
        f'{s.camera.rate_hz:g} Hz, seed {s.seed}, {result.wall_time_s:.1f} s wall'
        + ('  DIVERGED' if result.score.diverged else ''),
        f'  {"axis":6} {"RMS off (deg)":>14} {"RMS on (deg)":>13} {"true (dB)":>10} '
        f'{"measured (dB)":>14} {"-20dB (s)":>9} {"-40dB (s)":>9} {"peak":>6} {"sat":>6}',
    ]
    for name, axis in result.score.axes.items():
        mark = '' if axis.excited else '  (not excited)'
        lines.append(
            f'  {name:6} {axis.rms_off_deg:14.4f} {axis.rms_on_deg:13.5f} {_db(axis.attenuation_db):>10} '
            f'{_db(axis.attenuation_measured_db):>14} {axis.settle_20db_s:9.1f} {axis.settle_40db_s:9.1f} '
            f'{axis.peak_ratio:6.2f} {axis.saturation_fraction:6.1%}{mark}'
        )
    if result.score.target_lost_s > 0.0:
        lines.append(f'  target lost for {result.score.target_lost_s:.1f} s')
    lines += [f'  WARNING {text}' for text in run_warnings(result)]
    return '\n'.join(lines)


def _db(value: float) -> str:
    return f'{value:.2f}' if math.isfinite(value) else str(value)
