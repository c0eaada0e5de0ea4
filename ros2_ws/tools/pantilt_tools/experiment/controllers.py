"""The scenario's controller and tracker sections → the objects the nodes use.

``controller.params`` holds overrides of the preset's parameters, in the controller package's own
parameter classes: for ``asc`` the fields of ``pantilt_control.asc``'s parameters; for ``avc`` the fields
of ``pantilt_control.fxlms.AvcParameters`` plus ``inner`` (``InnerLoopParameters`` fields) and
``model_file`` (the identified secondary path; default: identified on the scenario's own rig).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from pantilt_tools.experiment.schema import (
    ScenarioError,
    build_dataclass,
    expect_mapping,
    join,
    refuse_unknown,
)

AVC_EXTRA_KEYS = ('inner', 'model_file')


@dataclass(frozen=True)
class AvcSettings:
    """Everything the feedback AVC needs besides the secondary-path model itself."""

    params: Any
    inner: Any
    model_file: str = ''


def _asc_module() -> Any:
    return importlib.import_module('pantilt_control.asc')


def asc_parameters(preset: str, overrides: Mapping[str, Any], path: str) -> Any:
    """The ASC parameters of ``preset`` with ``overrides`` applied (validated)."""
    asc = _asc_module()
    if preset not in asc.ASC_PRESETS:
        raise ScenarioError(
            _preset_path(path), f'one of {", ".join(asc.ASC_PRESETS)} expected, got {preset!r}'
        )
    return build_dataclass(asc.AscParameters, overrides, path, base=asc.ASC_PRESETS[preset])


def avc_settings(preset: str, overrides: Mapping[str, Any], path: str) -> AvcSettings:
    """The AVC parameters of ``preset`` with ``overrides`` applied, the inner-loop gains, the model file."""
    from pantilt_control.fxlms import AVC_PRESETS, AvcParameters
    from pantilt_control.inner_loop import InnerLoopParameters

    mapping = dict(overrides)
    inner_map = mapping.pop('inner', None)
    model_file = mapping.pop('model_file', '')
    allowed = [f.name for f in fields(AvcParameters)] + list(AVC_EXTRA_KEYS)
    refuse_unknown(overrides, allowed, path)
    if preset not in AVC_PRESETS:
        raise ScenarioError(_preset_path(path), f'one of {", ".join(AVC_PRESETS)} expected, got {preset!r}')
    params = build_dataclass(AvcParameters, mapping, path, base=AVC_PRESETS[preset])
    inner = build_dataclass(InnerLoopParameters, inner_map, join(path, 'inner'))
    if model_file and not isinstance(model_file, str):
        raise ScenarioError(join(path, 'model_file'), f'a file name expected, got {model_file!r}')
    if model_file and not Path(model_file).is_file():
        raise ScenarioError(join(path, 'model_file'), f'{model_file!r} does not exist')
    return AvcSettings(params=params, inner=inner, model_file=model_file or '')


def _preset_path(params_path: str) -> str:
    return params_path.rsplit('.', 1)[0] + '.preset' if '.' in params_path else 'preset'


def controller_parameters(section: Any, path: str) -> Any:
    """Validate the controller section's parameters now; returns them (None for ``off``).

    Raises:
        ScenarioError: an unknown or invalid override, with its key path.
    """
    overrides = expect_mapping(section.params, path)
    if section.type == 'off':
        if overrides:
            raise ScenarioError(path, 'the off controller takes no parameters')
        if section.preset != 'default':
            raise ScenarioError(_preset_path(path), 'the off controller has only the default preset')
        return None
    if section.type == 'asc':
        return asc_parameters(section.preset, overrides, path)
    return avc_settings(section.preset, overrides, path)


def tracker_parameters(overrides: Mapping[str, Any], path: str) -> Any:
    """The tracker's ``TrackerParameters`` with ``overrides`` (validated)."""
    from pantilt_vision.centroid import TrackerParameters

    return build_dataclass(TrackerParameters, overrides, path)


def make_tracker(scenario: Any) -> Any:
    """The tracker the scenario's vision node would run."""
    from pantilt_vision.centroid import CentroidTracker

    return CentroidTracker(tracker_parameters(scenario.tracker, 'tracker'))


def secondary_path_models(scenario: Any, settings: AvcSettings) -> Any:
    """The AVC's secondary-path models: from ``model_file``, or identified on the scenario's own rig."""
    from pantilt_control.sysid import load_secondary_path

    if settings.model_file:
        return load_secondary_path(settings.model_file, sample_rate_hz=scenario.camera.rate_hz)
    from pantilt_tools.experiment.identification import identified_secondary_path

    return identified_secondary_path(scenario, settings.inner)


def make_controller(scenario: Any) -> Any:
    """The control law of the scenario (an AxisController), or None for ``off``."""
    section = scenario.controller
    params = controller_parameters(section, 'controller.params')
    if section.type == 'off':
        return None
    if section.type == 'asc':
        asc = _asc_module()
        return asc.AdaptiveSlidingController(params)
    from pantilt_control.fxlms import FeedbackAvc

    return FeedbackAvc(params.params, secondary_path_models(scenario, params), params.inner)


def replace_params(section: Any, **overrides: Any) -> Any:
    """A controller section with more parameter overrides."""
    return replace(section, params={**dict(section.params), **overrides})
