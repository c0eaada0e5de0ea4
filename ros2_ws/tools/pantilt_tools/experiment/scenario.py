"""The scenario file: everything one experiment run needs, validated before anything runs.

A scenario is YAML (see docs/experiments.md for every key)::

    name: yaw-0.3
    seed: 1
    phases: {off_s: 30, on_s: 90, window_s: 30}
    disturbance:
      yaw:   [{amplitude_deg: 2.0, frequency_hz: 0.3, phase_deg: 0}]
      pitch: []
    rig: {m: [2132.0, 79100.0], friction: 0.5}        # any RigParameters field, plus joint_state_rate_hz,
                                                      # torque_dither (bool) and backend (sim |
                                                      # dynamixel-emulated, for --graph)
    camera: {rate_hz: 10, delay_frames: 1, focal_px: 800, occlusions: []}
    controller: {type: asc, preset: default, params: {}}
    target: {yaw: [{kind: sine, amplitude_deg: 10, frequency_hz: 0.02, start_s: 30}]}   # optional

The disturbance section also takes the ``sweep`` and ``steps`` tones of
:mod:`pantilt_tools.experiment.scheduled_tones`, and ``target`` the target's own motion
(:mod:`pantilt_tools.experiment.target_motion`); both only in-process (the nodes do not know them).

Unknown keys and invalid values are refused with a :class:`ScenarioError` naming the key path and the
reason. The sections are turned into the packages' own parameter classes (``RigParameters``,
``CameraParameters``, the tracker's and the controllers' parameters) here, so a scenario that loads is one
the nodes accept too.
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pantilt_hw.plant import RigParameters
from pantilt_hw.torque_dither import MAX_HOLD_S
from pantilt_tools.experiment.schema import (
    ScenarioError,
    build_dataclass,
    coerce,
    expect_mapping,
    join,
    refuse_unknown,
)

CONTROLLER_TYPES = ('asc', 'avc', 'off')
PRESETS = ('default', 'paper')
#: Keys of the camera section that the runner uses itself (the rest are CameraParameters fields).
CAMERA_RUN_KEYS = ('rate_hz', 'delay_frames', 'render', 'angle_noise_rad', 'occlusions', 'image_sign')

__all__ = [
    'CONTROLLER_TYPES',
    'PRESETS',
    'CameraSection',
    'ControllerSection',
    'Disturbance',
    'Phases',
    'Scenario',
    'ScenarioError',
    'load_scenario',
    'scenario_from_mapping',
]


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


@dataclass(frozen=True)
class Phases:
    """Durations of the run: control off, then on; RMS over the last ``window_s`` of each.

    Attributes:
        off_s: control-off phase, s (> 0).
        on_s: control-on phase, s (> 0).
        window_s: scoring window at the end of each phase, s (0 < window_s ≤ min(off_s, on_s)).
    """

    off_s: float = 30.0
    on_s: float = 90.0
    window_s: float = 30.0

    def __post_init__(self) -> None:
        """Cross-check the durations."""
        for name in ('off_s', 'on_s', 'window_s'):
            value = getattr(self, name)
            if not (_finite(value) and value > 0.0):
                raise ValueError(f'{name}: a finite duration > 0 s expected, got {value!r}')
        if self.window_s > min(self.off_s, self.on_s):
            raise ValueError(
                f'window_s: must not exceed the shorter phase ({min(self.off_s, self.on_s)} s), '
                f'got {self.window_s}'
            )

    @property
    def total_s(self) -> float:
        """Length of the whole run, s."""
        return self.off_s + self.on_s

    @property
    def off_window(self) -> tuple[float, float]:
        """Scoring window of the control-off phase, s."""
        return (self.off_s - self.window_s, self.off_s)

    @property
    def on_window(self) -> tuple[float, float]:
        """Scoring window of the control-on phase, s."""
        return (self.total_s - self.window_s, self.total_s)


@dataclass(frozen=True)
class Disturbance:
    """Base motion: the ``stewart_disturbance.waveforms.BaseMotion.from_config`` mapping, checked by it.

    Per axis (``x y z roll pitch yaw``) a list of components: tones (``amplitude_deg``, ``frequency_hz``,
    ``phase_deg``) or ``kind: chirp | sea | replay``; plus envelope keys (``ramp_s``, ``start_s``, …).

    Attributes:
        spec: the mapping, frozen.
        base_dir: directory that relative replay file names are resolved against.
    """

    spec: Mapping[str, Any] = field(default_factory=dict)
    base_dir: str = ''

    def config(self) -> dict[str, Any]:
        """The mapping as plain dicts and lists (what ``BaseMotion.from_config`` takes)."""
        return _thaw(self.spec)

    def moves(self, axis: str) -> bool:
        """True when ``axis`` carries any component of non-zero size."""
        spec = self.spec.get(axis)
        if not spec:
            return False
        components = (spec,) if isinstance(spec, Mapping) else spec
        for component in components:
            sizes = [v for k, v in component.items() if k.startswith(('amplitude', 'rms'))]
            if not sizes or any(v != 0 for v in sizes):
                return True
        return False

    def base_motion(self) -> Any:
        """The ``BaseMotion`` the disturbance node would generate for this section.

        With ``sweep``/``steps`` components: a :class:`~pantilt_tools.experiment.scheduled_tones.
        ScheduledMotion` (the same ``sample`` interface) that adds them.
        """
        from pantilt_tools.experiment.scheduled_tones import motion_from_config

        return motion_from_config(self.config(), base_dir=self.base_dir or None)

    @property
    def scheduled(self) -> bool:
        """True when the section holds ``sweep``/``steps`` components (in-process runs only)."""
        from pantilt_tools.experiment.scheduled_tones import split_scheduled

        return bool(split_scheduled(self.spec)[1])


@dataclass(frozen=True)
class CameraSection:
    """Camera and vision-loop settings.

    Attributes:
        rate_hz: frame rate = vision / outer-loop rate, Hz.
        delay_frames: image delivered this many frame periods after its exposure.
        render: False skips images: the measurement is the exact eq.-5 angle plus Gaussian noise.
        angle_noise_rad: that noise's standard deviation when ``render`` is False, rad.
        occlusions: windows ``(start_s, end_s)`` during which the target is hidden.
        image_sign: image angle → camera pointing error per axis (docs/architecture.md).
        parameters: the renderer's ``CameraParameters`` (focal_px, width, height, noise_std, …).
    """

    rate_hz: float = 10.0
    delay_frames: int = 1
    render: bool = True
    angle_noise_rad: float = 6e-5
    occlusions: tuple[tuple[float, float], ...] = ()
    image_sign: tuple[float, float] = (1.0, -1.0)
    parameters: Any = None

    def __post_init__(self) -> None:
        """Refuse rates, delays and windows that cannot be run."""
        if not (_finite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f'rate_hz: a finite rate > 0 Hz expected, got {self.rate_hz!r}')
        if self.delay_frames < 0:
            raise ValueError(f'delay_frames: ≥ 0 expected, got {self.delay_frames}')
        if not (_finite(self.angle_noise_rad) and self.angle_noise_rad >= 0.0):
            raise ValueError(f'angle_noise_rad: a finite value ≥ 0 expected, got {self.angle_noise_rad!r}')
        for i, (start, end) in enumerate(self.occlusions):
            if not (_finite(start) and _finite(end) and 0.0 <= start < end):
                raise ValueError(f'occlusions: window {i} must satisfy 0 ≤ start < end, got {(start, end)}')
        for value in self.image_sign:
            if value not in (1.0, -1.0):
                raise ValueError(f'image_sign: each value must be 1 or -1, got {self.image_sign!r}')


@dataclass(frozen=True)
class ControllerSection:
    """Which controller runs and how.

    Attributes:
        type: ``asc`` (adaptive sliding control), ``avc`` (feedback FxLMS) or ``off`` (zero torque).
        preset: ``default`` (the shipped parameters), ``paper`` (the paper's numbers) or another preset
            of the controller module (checked there).
        params: overrides of the preset's parameters (validated by the controller's parameter class).
    """

    type: str = 'asc'
    preset: str = 'default'
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Refuse unknown types and presets."""
        if self.type not in CONTROLLER_TYPES:
            raise ValueError(f'type: one of {", ".join(CONTROLLER_TYPES)} expected, got {self.type!r}')
        if not (isinstance(self.preset, str) and self.preset):
            raise ValueError(
                f'preset: a preset name expected (e.g. {", ".join(PRESETS)}), got {self.preset!r}'
            )


@dataclass(frozen=True)
class Scenario:
    """One experiment run.

    Attributes:
        name: a short name (file names, reports).
        seed: seed of every random source of the run (noise of camera, RVDT, tracker).
        description: free text.
        phases: durations and scoring window.
        disturbance: base motion.
        rig: the rig's ``RigParameters``.
        rig_backend: what runs the rig in a ``--graph`` run (``rig.backend``): ``sim``, the hardware node's
            simulator in lock-step, or ``dynamixel-emulated``, the hardware node's Dynamixel backend
            driving the rig emulator on a pseudo-terminal, on the wall clock (``RIG_BACKENDS``).
        joint_state_rate_hz: RVDT sampling rate = inner-loop rate, Hz.
        torque_dither: the hardware's torque writes dithered onto the amplifiers' grid (``rig.torque_dither``,
            the hardware node's ``torque_dither``; in-process the same dither before the plant).
        torque_dither_hold_s: the dither's shortest hold of a code, s (``rig.torque_dither_hold_s``).
        camera: camera and vision-loop settings.
        controller: controller choice and parameters.
        tracker: overrides of the tracker's parameters (``TrackerParameters`` fields).
        target: the target's own motion (``target`` section, :mod:`pantilt_tools.experiment.target_motion`),
            frozen; empty: it stands at bearing 0.
        source: the file it came from, if any.
    """

    name: str
    seed: int = 0
    description: str = ''
    phases: Phases = field(default_factory=Phases)
    disturbance: Disturbance = field(default_factory=Disturbance)
    rig: RigParameters = field(default_factory=RigParameters)
    rig_backend: str = 'sim'
    joint_state_rate_hz: float = 100.0
    torque_dither: bool = False
    torque_dither_hold_s: float = 0.0
    camera: CameraSection = field(default_factory=CameraSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    tracker: Mapping[str, Any] = field(default_factory=dict)
    target: Mapping[str, Any] = field(default_factory=dict)
    source: str = ''

    def target_motion(self) -> Any:
        """The target's :class:`~pantilt_tools.experiment.target_motion.TargetMotion`."""
        from pantilt_tools.experiment.target_motion import target_motion_from_config

        return target_motion_from_config(_thaw(self.target))

    def to_mapping(self) -> dict[str, Any]:
        """The scenario as the plain mapping :func:`scenario_from_mapping` reads back."""
        from pantilt_tools.experiment.schema import dataclass_to_plain

        camera = (
            dict(dataclass_to_plain(self.camera.parameters)) if self.camera.parameters is not None else {}
        )
        for key in CAMERA_RUN_KEYS:
            camera[key] = dataclass_to_plain(getattr(self.camera, key))
        rig = dataclass_to_plain(self.rig)
        rig['joint_state_rate_hz'] = self.joint_state_rate_hz
        if self.torque_dither:
            rig['torque_dither'] = True
        if self.torque_dither_hold_s:
            rig['torque_dither_hold_s'] = self.torque_dither_hold_s
        if self.rig_backend != 'sim':
            rig['backend'] = self.rig_backend
        return {
            'name': self.name,
            'seed': self.seed,
            'description': self.description,
            'phases': dataclass_to_plain(self.phases),
            'disturbance': self.disturbance.config(),
            'rig': rig,
            'camera': camera,
            'controller': {
                'type': self.controller.type,
                'preset': self.controller.preset,
                'params': _thaw(self.controller.params),
            },
            'tracker': _thaw(self.tracker),
            **({'target': _thaw(self.target)} if self.target else {}),
        }


TOP_KEYS = ('name', 'seed', 'description', 'phases', 'disturbance', 'rig', 'camera', 'controller', 'tracker',
            'target')


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return types.MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _disturbance(value: Any, path: str, base_dir: str) -> Disturbance:
    mapping = expect_mapping(value, path)
    disturbance = Disturbance(spec=_freeze(dict(mapping)), base_dir=base_dir)
    try:
        disturbance.base_motion()
    except (ValueError, TypeError, KeyError, OSError) as exc:
        message = str(exc)
        head, _, rest = message.partition(':')
        if head and rest and ' ' not in head:
            raise ScenarioError(join(path, head), rest.strip()) from None
        raise ScenarioError(path, message) from None
    return disturbance


#: The values of ``rig.backend`` (see :class:`Scenario`).
RIG_BACKENDS = ('sim', 'dynamixel-emulated')


def _rig(value: Any, path: str) -> tuple[RigParameters, float, str, bool, float]:
    mapping = dict(expect_mapping(value, path))
    backend = coerce(mapping.pop('backend', 'sim'), str, join(path, 'backend'))
    dither = coerce(mapping.pop('torque_dither', False), bool, join(path, 'torque_dither'))
    hold = coerce(mapping.pop('torque_dither_hold_s', 0.0), float, join(path, 'torque_dither_hold_s'))
    if not (math.isfinite(hold) and 0.0 <= hold <= MAX_HOLD_S):
        raise ScenarioError(join(path, 'torque_dither_hold_s'),
                            f'a duration in [0, {MAX_HOLD_S:g}] s expected, got {hold!r}')
    if backend not in RIG_BACKENDS:
        raise ScenarioError(join(path, 'backend'),
                            f'one of {", ".join(RIG_BACKENDS)} expected, got {backend!r}')
    rate = 100.0
    if 'joint_state_rate_hz' in mapping:
        rate = coerce(mapping.pop('joint_state_rate_hz'), float, join(path, 'joint_state_rate_hz'))
        if not (math.isfinite(rate) and rate > 0.0):
            raise ScenarioError(
                join(path, 'joint_state_rate_hz'), f'a finite rate > 0 Hz expected, got {rate!r}'
            )
    return build_dataclass(RigParameters, mapping, path), rate, backend, dither, hold


def _camera(value: Any, path: str) -> CameraSection:
    from pantilt_hw.scene import CameraParameters

    mapping = expect_mapping(value, path)
    run = {k: v for k, v in mapping.items() if k in CAMERA_RUN_KEYS}
    rest = {k: v for k, v in mapping.items() if k not in CAMERA_RUN_KEYS}
    try:
        parameters = build_dataclass(CameraParameters, rest, path)
    except ScenarioError as exc:
        if exc.path.startswith(join(path, '')) and 'unknown key' in exc.reason:
            raise ScenarioError(
                exc.path, exc.reason.replace('allowed: ', f'allowed: {", ".join(CAMERA_RUN_KEYS)}, ')
            ) from None
        raise
    section = build_dataclass(CameraSection, run, path)
    return CameraSection(**{**{k: getattr(section, k) for k in CAMERA_RUN_KEYS}, 'parameters': parameters})


def _controller(value: Any, path: str, base_dir: str = '') -> ControllerSection:
    mapping = dict(expect_mapping(value, path))
    params = dict(expect_mapping(mapping.pop('params', None), join(path, 'params')))
    model_file = params.get('model_file')
    if isinstance(model_file, str) and model_file and base_dir and not Path(model_file).is_absolute():
        params['model_file'] = str(Path(base_dir) / model_file)   # relative to the scenario's folder
    section = build_dataclass(ControllerSection, mapping, path)
    section = ControllerSection(type=section.type, preset=section.preset, params=_freeze(dict(params)))
    # The controller's own parameter class checks the overrides now, not at the end of a long run.
    from pantilt_tools.experiment.controllers import controller_parameters

    controller_parameters(section, join(path, 'params'))
    return section


def _tracker(value: Any, path: str) -> Mapping[str, Any]:
    mapping = expect_mapping(value, path)
    from pantilt_tools.experiment.controllers import tracker_parameters

    tracker_parameters(mapping, path)
    return _freeze(dict(mapping))


def _target(value: Any, path: str) -> Mapping[str, Any]:
    from pantilt_tools.experiment.target_motion import TargetMotionError, target_motion_from_config

    mapping = expect_mapping(value, path)
    try:
        target_motion_from_config(mapping)
    except TargetMotionError as exc:
        head, _, rest = str(exc).partition(':')
        raise ScenarioError(join(path, head), rest.strip()) from None
    return _freeze(dict(mapping))


def scenario_from_mapping(data: Any, source: str = '') -> Scenario:
    """Build a :class:`Scenario` from a mapping (a loaded YAML document).

    Args:
        data: the document.
        source: where it came from (kept in the scenario, used in messages).

    Raises:
        ScenarioError: an unknown key or an invalid value, with its key path and the reason.
    """
    mapping = expect_mapping(data, '')
    refuse_unknown(mapping, TOP_KEYS, '')
    if 'name' not in mapping:
        raise ScenarioError('name', 'required')
    name = coerce(mapping['name'], str, 'name')
    if not name.strip():
        raise ScenarioError('name', 'must not be empty')
    seed = coerce(mapping.get('seed', 0), int, 'seed')
    if seed < 0:
        raise ScenarioError('seed', f'≥ 0 expected, got {seed}')
    rig, js_rate, rig_backend, torque_dither, dither_hold = _rig(mapping.get('rig'), 'rig')
    return Scenario(
        name=name,
        seed=seed,
        description=coerce(mapping.get('description', ''), str, 'description'),
        phases=build_dataclass(Phases, mapping.get('phases'), 'phases'),
        disturbance=_disturbance(
            mapping.get('disturbance'), 'disturbance', str(Path(source).parent) if source else ''
        ),
        rig=rig,
        rig_backend=rig_backend,
        torque_dither=torque_dither,
        torque_dither_hold_s=dither_hold,
        joint_state_rate_hz=js_rate,
        camera=_camera(mapping.get('camera'), 'camera'),
        controller=_controller(mapping.get('controller'), 'controller',
                               str(Path(source).parent) if source else ''),
        tracker=_tracker(mapping.get('tracker'), 'tracker'),
        target=_target(mapping.get('target'), 'target'),
        source=source,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ScenarioError: the file is missing, not YAML, or invalid (the message starts with the file name).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ScenarioError(str(path), f'cannot read: {exc.strerror or exc}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(str(path), f'not valid YAML: {exc}') from None
    try:
        return scenario_from_mapping(data, source=str(path))
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc.path}' if exc.path else str(path), exc.reason) from None
