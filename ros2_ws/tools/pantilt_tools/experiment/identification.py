"""The AVC's secondary-path model for a scenario that names no ``model_file``.

As in the paper, the model is identified off line on the nominal rig (the reference rig), not on the
scenario's own rig: a plant-gain-mismatch scenario then really runs the AVC with a mismatched model. The
file ``pantilt identify`` writes (``ros2_ws/config/avc_secondary_path_<rate>hz.yaml``) is used when it fits
the scenario's timing and inner loop; otherwise a model is identified with
:func:`pantilt_tools.identify.identify_secondary_path` and cached in the repository's
``results/cache/``, so the in-process and the graph runner load the same file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

CACHE_DIR = Path(__file__).resolve().parents[4] / 'results' / 'cache'


def _key(scenario: Any, inner: Any) -> dict[str, Any]:
    return {
        'frame_rate_hz': scenario.camera.rate_hz,
        'delay_frames': scenario.camera.delay_frames,
        'joint_state_rate_hz': scenario.joint_state_rate_hz,
        'inner': dataclasses.asdict(inner),
    }


def model_file_for(scenario: Any, inner: Any) -> Path:
    """The secondary-path file for the scenario's timing and inner loop (identified and cached if needed)."""
    from pantilt_control.inner_loop import InnerLoopParameters
    from pantilt_control.sysid import save_secondary_path
    from pantilt_tools.identify import default_output, identify_secondary_path

    rate = scenario.camera.rate_hz
    shipped = default_output(rate)
    standard = scenario.camera.delay_frames == 1 and scenario.joint_state_rate_hz == 100.0
    if shipped.is_file() and standard and inner == InnerLoopParameters():
        return shipped
    key = _key(scenario, inner)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    path = CACHE_DIR / f'avc_secondary_path_{rate:g}hz_{digest}.yaml'
    if path.is_file():
        return path
    ident = identify_secondary_path(
        frame_rate_hz=rate,
        delay_frames=scenario.camera.delay_frames,
        joint_state_rate_hz=scenario.joint_state_rate_hz,
        inner=inner,
        command='pantilt experiment (identified on the reference rig for '
        + json.dumps(key, sort_keys=True)
        + ')',
    )
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f'.{os.getpid()}.tmp')
    save_secondary_path(tmp, ident.models, header=ident.report(), overwrite=True)
    os.replace(tmp, path)  # atomic: parallel workers may race to write the same model
    return path


def identified_secondary_path(scenario: Any, inner: Any) -> Any:
    """The two models [pan, tilt] for ``scenario`` (see :func:`model_file_for`)."""
    from pantilt_control.sysid import load_secondary_path

    return load_secondary_path(model_file_for(scenario, inner), sample_rate_hz=scenario.camera.rate_hz)
