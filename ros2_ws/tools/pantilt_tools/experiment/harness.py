"""The closed loop in one process: the graph's own classes wired by function calls instead of topics.

Plant (``pantilt_hw.plant``), camera (``pantilt_hw.scene``), tracker (``pantilt_vision.centroid``) and a
controller (``pantilt_control``: anything with the AxisController protocol of docs/architecture.md) are the
objects the nodes wrap; this module only orders their calls in time, the way the live graph does:

- every ``1/joint_state_rate_hz`` s the RVDTs are sampled and ``controller.inner_command`` answers with the
  torque held until the next sample (the hardware node's joint-state rate and the controller's inner loop);
- frame k is exposed at ``t_k = k/frame_rate_hz`` and delivered ``delay_frames`` frame periods later, when
  ``controller.update(t_k, …)`` runs on it and its torque is applied at once (the tracker and the
  controller take no time here; in the graph they take a millisecond or two);
- before ``off_s`` the motors get zero torque and the controller is not called; at ``off_s`` it is reset.

Events that fall on the same instant run in the order exposure, delivery, joint-state sample.

A target that moves (``LoopConfig.target``, an object with ``bearing(times) -> (2, N)`` rad) is rendered at
its bearing r; the pointing error is then x − r (the trace keeps x and r apart).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pantilt_hw.plant import PanTiltPlant, RigParameters
from pantilt_hw.scene import CameraParameters, TargetScene
from pantilt_hw.seeding import simulator_seeds
from pantilt_hw.torque_dither import TorqueDither
from stewart_disturbance.waveforms import AXES, BaseMotion

_YAW = AXES.index('yaw')
_PITCH = AXES.index('pitch')


class AxisController(Protocol):
    """What the harness (and the controller node) needs of a control law; both axes in one object."""

    estimates: dict[str, np.ndarray]

    def reset(self) -> None:
        """Forget all state (called when control turns on)."""

    def update(self, t: float, error: np.ndarray, joint_angle: np.ndarray, found: bool) -> np.ndarray:
        """Run the law on one vision sample; return the torque [pan, tilt] (N·m) to apply now."""

    def inner_command(self, t: float, joint_angle: np.ndarray, joint_rate: np.ndarray) -> np.ndarray:
        """Answer one joint-state sample with the torque [pan, tilt] (N·m) to hold until the next."""


class Tracker(Protocol):
    """What the harness needs of the vision tracker."""

    def process(self, image: np.ndarray, fx: float, fy: float, cx: float, cy: float):
        """Return a measurement with ``found``, ``yaw``, ``pitch`` (rad)."""


@dataclass(frozen=True)
class LoopConfig:
    """Timing and models of one closed-loop run.

    Attributes:
        rig: the plant's constants.
        camera: the camera's and the target's constants.
        frame_rate_hz: camera frame rate = vision and outer-loop rate, Hz.
        delay_frames: an image is delivered this many frame periods after its exposure, frames (≥ 0).
        joint_state_rate_hz: RVDT sampling rate = inner-loop rate, Hz.
        torque_dither: every torque goes through the hardware node's dither onto the rig's grid
            (:class:`pantilt_hw.torque_dither.TorqueDither`, as the drive loop writes it) before the plant.
        torque_dither_hold_s: the dither's shortest hold of a code, s.
        off_s: duration of the control-off phase (zero torque), s.
        on_s: duration of the control-on phase, s.
        occlusions: windows ``(start_s, end_s)`` in which the target is hidden.
        render: render images and run the tracker; False: the measured angle is the true camera angle
            plus Gaussian noise of ``angle_noise_rad`` (fast, for tuning sweeps).
        angle_noise_rad: the measurement noise used when ``render`` is False, rad.
        image_sign: maps eq. 5's image angles to camera pointing errors (docs/architecture.md).
        divergence_rad: a camera angle beyond this (or non-finite) marks the run diverged, rad.
        seed: seed of every random generator of the run.
        target: the target's motion (``bearing(times)`` → (2, N) rad, e.g.
            :class:`~pantilt_tools.experiment.target_motion.TargetMotion`); None: it stands at bearing 0.
    """

    rig: RigParameters = field(default_factory=RigParameters)
    camera: CameraParameters = field(default_factory=CameraParameters)
    frame_rate_hz: float = 10.0
    delay_frames: int = 1
    joint_state_rate_hz: float = 100.0
    torque_dither: bool = False
    torque_dither_hold_s: float = 0.0
    off_s: float = 30.0
    on_s: float = 90.0
    occlusions: tuple[tuple[float, float], ...] = ()
    render: bool = True
    angle_noise_rad: float = 6e-5
    image_sign: tuple[float, float] = (1.0, -1.0)
    divergence_rad: float = 0.35
    seed: int = 0
    target: Any = None

    def __post_init__(self) -> None:
        """Refuse timings that cannot run."""
        for name in ('frame_rate_hz', 'joint_state_rate_hz'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name}: a positive rate in Hz expected, got {value!r}')
        if not (isinstance(self.delay_frames, int) and self.delay_frames >= 0):
            raise ValueError(f'delay_frames: a whole number ≥ 0 expected, got {self.delay_frames!r}')
        if not (self.off_s >= 0.0 and self.on_s >= 0.0 and math.isfinite(self.off_s + self.on_s)):
            raise ValueError(f'off_s, on_s: durations ≥ 0 expected, got {self.off_s!r}, {self.on_s!r}')
        for window in self.occlusions:
            if len(window) != 2 or not window[0] <= window[1]:
                raise ValueError(f'occlusions: (start_s, end_s) with start ≤ end expected, got {window!r}')
        if self.angle_noise_rad < 0.0:
            raise ValueError(f'angle_noise_rad: ≥ 0 expected, got {self.angle_noise_rad!r}')
        if len(self.image_sign) != 2 or any(abs(s) != 1.0 for s in self.image_sign):
            raise ValueError(f'image_sign: two values of ±1 expected, got {self.image_sign!r}')

    @property
    def duration_s(self) -> float:
        """Length of the whole run, s."""
        return self.off_s + self.on_s


@dataclass
class Trace:
    """What happened in a run.

    Arrays at the joint-state rate (N samples): ``t`` (s), ``camera_angle`` x (rad, the true pointing
    error), ``joint_angle`` q (rad), ``base_angle`` θ (rad), ``torque_command`` (the D/A output, N·m),
    ``applied_torque`` (after the lag, N·m), ``saturated`` (bool), ``target_angle`` the target's bearing r
    (rad; zeros when it stands still: the pointing error is ``camera_angle − target_angle``). Arrays per
    delivered frame (M):
    ``frame_t`` (capture stamp, s), ``error`` (measured x̃, rad; NaN when the target was lost), ``found``,
    and ``estimates[name]`` (M, 2) from the controller after each update (NaN while control was off).
    """

    t: np.ndarray
    camera_angle: np.ndarray
    joint_angle: np.ndarray
    base_angle: np.ndarray
    torque_command: np.ndarray
    applied_torque: np.ndarray
    saturated: np.ndarray
    frame_t: np.ndarray
    error: np.ndarray
    found: np.ndarray
    estimates: dict[str, np.ndarray]
    control_on_s: float
    diverged: bool
    diverged_at_s: float | None
    target_angle: np.ndarray | None = None

    def __post_init__(self) -> None:
        """A trace without a target motion has its target at 0."""
        if self.target_angle is None:
            self.target_angle = np.zeros_like(self.camera_angle)

    @property
    def saturated_fraction(self) -> np.ndarray:
        """Share of joint-state samples with control on in which the D/A saturated, per axis."""
        on = self.t >= self.control_on_s
        if not np.any(on):
            return np.zeros(2)
        return self.saturated[on].mean(axis=0)


def _in_windows(t: float, windows: tuple[tuple[float, float], ...]) -> bool:
    return any(start <= t < end for start, end in windows)


def base_angles(config: LoopConfig, base_motion: BaseMotion, times: np.ndarray) -> np.ndarray:
    """Effective base angle θ (2, len(times)) at the given instants (rad)."""
    sample = base_motion.sample(np.asarray(times, dtype=float))
    value = np.asarray(sample.value)
    return PanTiltPlant.effective_base_angle(value[_YAW], value[_PITCH], config.rig)


def simulate(
    config: LoopConfig,
    base_motion: BaseMotion,
    controller: AxisController | None,
    tracker: Tracker | None = None,
    *,
    stop_on_divergence: bool = True,
) -> Trace:
    """Run the closed loop of ``config`` against ``base_motion``.

    Args:
        config: timing and models.
        base_motion: the Stewart platform's motion (yaw and pitch are used).
        controller: the control law, or None for a run with the motors off throughout.
        tracker: the vision tracker used when ``config.render``; default: pantilt_vision's with its
            default parameters.
        stop_on_divergence: end the run at the first sample beyond ``config.divergence_rad``.

    Returns:
        The trace of the run.
    """
    plant_seed, scene_seed = simulator_seeds(config.seed)  # as the hardware node's sim driver does
    rng = np.random.default_rng(scene_seed)  # the measurement noise when images are not rendered
    plant = PanTiltPlant(config.rig, seed=plant_seed)
    scene = None
    fx = fy = cx = cy = 0.0
    if config.render:
        scene = TargetScene(config.camera, seed=scene_seed)
        k = scene.camera_info_k()
        fx, cx, fy, cy = k[0], k[2], k[4], k[5]
        if tracker is None:
            from pantilt_vision.centroid import CentroidTracker, TrackerParameters

            tracker = CentroidTracker(TrackerParameters())
    sign = np.asarray(config.image_sign, dtype=float)

    js_period = 1.0 / config.joint_state_rate_hz
    frame_period = 1.0 / config.frame_rate_hz
    n_js = math.floor(config.duration_s / js_period + 1e-9) + 1
    n_frames = math.floor(config.duration_s / frame_period + 1e-9) + 1
    js_times = np.arange(n_js) * js_period
    exposure_times = np.arange(n_frames) * frame_period
    # Events are ordered on integer nanosecond ticks computed from their indices, so that instants that
    # coincide nominally (a delivery and a joint-state sample) coincide exactly, whatever the float sums.
    js_ticks = [round(j * 1e9 / config.joint_state_rate_hz) for j in range(n_js)]
    exposure_ticks = [round(k * 1e9 / config.frame_rate_hz) for k in range(n_frames)]
    delivery_ticks = [round((k + config.delay_frames) * 1e9 / config.frame_rate_hz) for k in range(n_frames)]
    on_tick = round(config.off_s * 1e9)
    theta_js = base_angles(config, base_motion, js_times).T
    theta_exposure = base_angles(config, base_motion, exposure_times).T
    if config.target is not None:
        target_js = np.asarray(config.target.bearing(js_times), dtype=float).reshape(2, -1).T
        target_exposure = np.asarray(config.target.bearing(exposure_times), dtype=float).reshape(2, -1).T
    else:
        target_js = np.zeros((n_js, 2))
        target_exposure = np.zeros((n_frames, 2))
    control_on_s = config.off_s

    camera_angle = np.full((n_js, 2), np.nan)
    joint_angle = np.full((n_js, 2), np.nan)
    torque_command = np.full((n_js, 2), np.nan)
    applied_torque = np.full((n_js, 2), np.nan)
    saturated = np.zeros((n_js, 2), dtype=bool)
    frame_t: list[float] = []
    errors: list[np.ndarray] = []
    founds: list[bool] = []
    estimates: dict[str, list[np.ndarray]] = {}
    nan2 = np.full(2, np.nan)

    pending: deque[tuple[float, float, np.ndarray, np.ndarray, bool]] = deque()
    active = False
    diverged_at: float | None = None
    tick_now = 0
    i_js = 0
    i_exp = 0

    def advance_to(tick: int) -> None:
        nonlocal tick_now
        if tick > tick_now:
            plant.advance((tick - tick_now) * 1e-9)
            tick_now = tick

    grid = plant.torque_grid if config.torque_dither else None
    dither = None if grid is None else TorqueDither(grid, (math.inf, math.inf), config.torque_dither_hold_s)

    def apply(torque: np.ndarray, periodic: bool = False) -> None:
        if dither is not None:
            torque = dither.output(tick_now * 1e-9, torque, periodic)
        plant.set_torque_command(torque)

    while i_js < n_js:
        tick_js = js_ticks[i_js]
        tick_exp = exposure_ticks[i_exp] if i_exp < n_frames else math.inf
        tick_del = pending[0][0] if pending else math.inf
        tick_next = min(tick_js, tick_exp, tick_del)
        advance_to(tick_next)

        if tick_exp == tick_next:  # exposure: the camera sees the attitude now
            t_exp = exposure_times[i_exp]
            x = theta_exposure[i_exp] + plant.joint_angle
            r = target_exposure[i_exp]
            q_meas, _ = plant.measure_joints()
            visible = not _in_windows(t_exp, config.occlusions)
            if scene is not None and tracker is not None:
                if config.target is None:
                    image = scene.render(x, target_visible=visible)
                else:
                    image = scene.render(x, target_visible=visible, target_offset=r)
                meas = tracker.process(image, fx, fy, cx, cy)
                found = bool(meas.found)
                error = sign * np.array([meas.yaw, meas.pitch]) if found else nan2.copy()
            else:
                found = visible
                error = (x - r) + rng.normal(0.0, config.angle_noise_rad, 2) if found else nan2.copy()
            pending.append((delivery_ticks[i_exp], t_exp, error, q_meas, found))
            i_exp += 1
            continue

        if tick_del == tick_next:  # delivery: the controller runs on the frame
            _, stamp, error, q_meas, found = pending.popleft()
            frame_t.append(stamp)
            errors.append(error)
            founds.append(found)
            if not active and controller is not None and tick_del >= on_tick:
                controller.reset()
                active = True
            if active:
                apply(np.asarray(controller.update(stamp, error, q_meas, found), dtype=float))
                if hasattr(controller, 'after_update'):      # as the node does after publishing
                    controller.after_update()
                for name, value in controller.estimates.items():
                    history = estimates.setdefault(name, [nan2] * (len(frame_t) - 1))
                    history.append(np.array(value, dtype=float))
            else:
                for name in estimates:
                    estimates[name].append(nan2)
            continue

        # joint-state sample: the RVDTs are read, the inner loop answers
        t_js = js_times[i_js]
        if not active and controller is not None and tick_js >= on_tick:
            controller.reset()
            active = True
        if active:
            q_meas, qd_meas = plant.measure_joints()
            apply(np.asarray(controller.inner_command(t_js, q_meas, qd_meas), dtype=float), periodic=True)
        x = theta_js[i_js] + plant.joint_angle
        camera_angle[i_js] = x
        joint_angle[i_js] = plant.joint_angle
        torque_command[i_js] = plant.torque_command
        applied_torque[i_js] = plant.applied_torque
        saturated[i_js] = plant.dac_saturated
        pointing = x - target_js[i_js]
        i_js += 1
        within = np.all(np.isfinite(pointing)) and np.all(np.abs(pointing) <= config.divergence_rad)
        if diverged_at is None and not within:
            diverged_at = t_js
            if stop_on_divergence:
                break

    n = i_js
    return Trace(
        t=js_times[:n],
        camera_angle=camera_angle[:n],
        joint_angle=joint_angle[:n],
        base_angle=theta_js[:n],
        torque_command=torque_command[:n],
        applied_torque=applied_torque[:n],
        saturated=saturated[:n],
        frame_t=np.asarray(frame_t),
        error=np.asarray(errors).reshape(-1, 2),
        found=np.asarray(founds, dtype=bool),
        estimates={name: np.asarray(values).reshape(-1, 2) for name, values in estimates.items()},
        control_on_s=control_on_s,
        diverged=diverged_at is not None,
        diverged_at_s=diverged_at,
        target_angle=target_js[:n],
    )
