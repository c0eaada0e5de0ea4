"""The hardware node's simulation thread (backend ``sim``): steps the simulated rig, owns time (ROS-free).

Within one instant it handles what the rig says is due (:mod:`pantilt_hw.rig`): ``/clock`` (sim_time) →
exposure → deliveries of due frames (lock-step: wait for each one's ack) → joint states + ground truth
(lock-step with ``lockstep_joint_states``: wait for the ack) → torque for the next step (the safety
layer's verdict at this instant, on the true joint angle) → advance, paced by :class:`~pantilt_hw.rig.Pacer`:

- ``sim_time`` false: at the wall clock's pace (real time); stamps are wall time at configure + sim time; a
  simulation held up (a loaded host) catches up with the wall clock rather than falling behind it.
- ``sim_time`` true: as fast as it can (or at ``real_time_factor`` when > 0); stamps are sim time and a
  clock tick goes out every ``clock_period_s``. With ``lockstep`` it waits, after each image (and each
  joint-state sample with ``lockstep_joint_states``), for the controller's ack with that stamp, and (with
  ``lockstep_base_motion``) for the base motion to cover each sampled instant (:mod:`pantilt_hw.lockstep`).

Commands are applied from the sim instant at which they arrive; the watchdog runs on sim time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pantilt_hw.base_motion import BaseCoverage, trajectory_samples
from pantilt_hw.drive_loop import DriveLoop, Log, LoopOutputs, stamp_ns
from pantilt_hw.drivers.sim import SimConfig, SimDriver
from pantilt_hw.lockstep import BaseMotionWait, LockstepAcks
from pantilt_hw.rig import Frame, GroundTruth, Pacer, RigEvent, SimulatedRig
from pantilt_hw.safety import SafetyLayer, WatchdogEvent

__all__ = ['BASE_MOTION_LOST_S', 'SimCounters', 'SimOutputs', 'SimulationLoop']

#: Sim time past the last base-motion sample after which ``/diagnostics`` warns that it stopped coming, s
#: (the disturbance node sends 0.05-0.25 s ahead at 100 Hz).
BASE_MOTION_LOST_S = 0.5


class SimOutputs(LoopOutputs, Protocol):
    """What the simulation hands out besides joint states (the node publishes it)."""

    def clock(self, stamp_ns: int) -> None:
        """A clock tick (sim_time), ns."""

    def image(self, stamp_ns: int, frame: Frame) -> None:
        """A delivered frame, stamped with its exposure instant (ns)."""

    def ground_truth(self, stamp_ns: int, truth: GroundTruth) -> None:
        """The truth at a joint-state sample (same stamp, ns)."""


@dataclass
class SimCounters:
    """What the simulation did, for /diagnostics."""

    joint_states: int = 0
    images: int = 0
    clock: int = 0
    base_motion_msgs: int = 0
    base_motion_dropped: int = 0
    acks: int = 0
    acks_dropped: int = 0
    acks_stale: int = 0
    lockstep_misses: dict[str, int] = field(default_factory=lambda: {'image': 0, 'joint_states': 0})


class SimulationLoop(DriveLoop):
    """The simulation thread (see the module docstring).

    Args:
        driver: the sim driver (closed; opened by ``start``).
        safety: the safety layer.
        config: the simulator's settings (replaced at run time with the live ones: :attr:`config`).
        outputs: where samples, images, ground truth and clock ticks go.
        log: where the loop reports.
        epoch_s: the instant of sim time 0 on the stamps' clock, s (0 with ``sim_time``, the wall clock at
            configure without).
        running: False once the process is shutting down.

    Attributes:
        config: the settings in force; the node replaces it (under ``lock``) when a live parameter changes.
        acks: the lock-step acks received.
        base_wait: the lock-step wait on the base motion.
        counters: what the simulation did.
        coverage: how the base motion covered the latest joint-state sample.
    """

    def __init__(self, driver: SimDriver, safety: SafetyLayer, config: SimConfig, outputs: SimOutputs,
                 log: Log, epoch_s: float = 0.0, running: Callable[[], bool] = lambda: True,
                 torque_dither: bool = False, torque_dither_hold_s: float = 0.0) -> None:
        """Nothing started."""
        super().__init__(driver, safety, log, running, torque_dither=torque_dither,
                         torque_dither_hold_s=torque_dither_hold_s)
        self.sim_driver = driver
        self.config = config
        self.outputs = outputs
        self._epoch_s = epoch_s
        self.rig: SimulatedRig | None = None
        self.acks = LockstepAcks()
        self.acks.reset(image=config.lockstep, joint_states=config.lockstep and config.lockstep_joint_states)
        self.base_wait = BaseMotionWait(self._base_last_time)
        self.counters = SimCounters()
        self.coverage = BaseCoverage.NONE
        self.pacer: Pacer | None = None
        self._t = 0.0
        self._clock_t = -math.inf
        self._diag_mark: tuple[float, float] | None = None
        self._rtf = math.nan

    # -- the node's side ----------------------------------------------------------------------------
    @property
    def epoch_s(self) -> float:
        """The instant of sim time 0 on the stamps' clock, s."""
        return self._epoch_s

    def now(self) -> float:
        """Sim time, s."""
        return self._t

    def start(self) -> None:
        """Open the sim driver (build the rig at time 0) and start the simulation thread."""
        self.sim_driver.open()
        self.rig = self.sim_driver.simulation
        self._start_thread('pantilt_sim')

    def enable(self) -> None:
        """Power stage on, zero torque until a fresh command."""
        with self.lock:
            self.safety.reset()
            self.driver.enable()
            self._start_dither()
            self.active = True

    def disable(self) -> None:
        """Zero torque, power stage off; the simulation runs on."""
        with self.lock:
            self.active = False
            self.driver.disable()
            self.safety.reset()

    def stop(self) -> None:
        """Power off, release every wait, join the thread, close the driver."""
        self.disable()
        self._stop.set()
        self.acks.stop()
        self.base_wait.stop()
        self._join()
        with self.lock:
            self.driver.close()
        self.rig = None

    def take_base_motion(self, data: bytes) -> str | None:
        """Add the samples of one serialised ``/stewart/base_motion`` message; why it was dropped, or None."""
        if self.rig is None:
            return None
        try:
            samples = trajectory_samples(data, self._epoch_s)
            with self.lock:
                if self.rig is None:
                    return None
                for sample in samples:
                    self.rig.add_base_sample(*sample)
        except ValueError as exc:
            self.counters.base_motion_dropped += 1
            return str(exc)
        self.counters.base_motion_msgs += 1
        self.base_wait.arrived()
        return None

    def take_ack(self, kind: str, stamp: int) -> None:
        """A ``/control/processed`` ack (``frame_id`` ``kind``, stamp in ns)."""
        if kind not in ('image', 'joint_states', ''):
            self.counters.acks_dropped += 1
            return
        self.counters.acks += 1
        if not self.acks.add(kind, stamp):
            self.counters.acks_stale += 1

    def warning(self) -> str | None:
        """A static base while no base motion covers the samples, or a held one once it stopped coming."""
        if self.coverage in (BaseCoverage.NONE, BaseCoverage.BEFORE):
            return 'no base motion received: static base'
        last = self._base_last_time()
        if self.coverage is BaseCoverage.EXTRAPOLATED and last is not None \
                and self._t - last > BASE_MOTION_LOST_S:
            return f'base motion lost: none for {self._t - last:.1f} s, the base held at its last angle'
        return None

    def diagnostics(self) -> dict[str, Any]:
        """Sim time, real-time factor, publication and lock-step counters."""
        now = time.monotonic()
        t = self._t
        if self._diag_mark is not None:
            wall_dt = now - self._diag_mark[0]
            self._rtf = (t - self._diag_mark[1]) / wall_dt if wall_dt > 0 else math.nan
        self._diag_mark = (now, t)
        c = self.counters
        cfg = self.config
        return {
            'sim_time_s': round(t, 6), 'real_time_factor': round(self._rtf, 3),
            'joint_states_published': c.joint_states, 'images_published': c.images,
            'clock_published': c.clock, 'joint_state_rate_hz_sim': cfg.joint_state_rate_hz,
            'frame_rate_hz_sim': cfg.timing.frame_rate_hz, 'base_motion': self.coverage.name.lower(),
            'base_motion_msgs': c.base_motion_msgs, 'base_motion_dropped': c.base_motion_dropped,
            'base_motion_misses': self.base_wait.misses, 'lockstep_acks': c.acks,
            'lockstep_acks_dropped': c.acks_dropped,
            'lockstep_acks_stale': c.acks_stale, 'lockstep_acks_kept': len(self.acks),
            'lockstep_misses_image': c.lockstep_misses['image'],
            'lockstep_misses_joint_states': c.lockstep_misses['joint_states'],
            'pacing_overruns': self.pacer.overruns if self.pacer is not None else 0,
            **self.dither_diagnostics()}

    # -- the simulation thread ----------------------------------------------------------------------
    def _apply_driver_config(self, driver_config: SimConfig) -> None:
        self.config = driver_config

    def _base_last_time(self) -> float | None:
        rig = self.rig
        return rig.base_motion.last_time if rig is not None else None

    def _on_error(self) -> None:
        self.log.error(f'simulation stopped: {self.error}')
        self.disable()

    def _wait_ack(self, kind: str, stamp: int) -> None:
        if not self.acks.wait(kind, stamp, self.config.lockstep_timeout_s):
            self.counters.lockstep_misses[kind] += 1

    def _wait_base(self, t: float) -> None:
        """Lock-step: wait until the base motion covers ``t`` (see ``BaseMotionWait.wait``).

        Before blocking at ``t`` > 0, publish ``/clock`` at ``t`` when the last one is older.
        """
        cfg = self.config
        if not cfg.lockstep_base_motion:
            return

        def clock_at_t() -> None:
            if cfg.sim_time and t > self._clock_t:
                self._publish_clock(t)

        self.base_wait.wait(t, cfg.lockstep_timeout_s, clock_at_t)

    def _publish_clock(self, t: float) -> None:
        self.outputs.clock(stamp_ns(self._epoch_s, t))
        self.counters.clock += 1
        self._clock_t = t

    def _handle(self, event: RigEvent, rig: SimulatedRig, lockstep: bool) -> None:
        """One event due now (``rig.due()``)."""
        cfg = self.config
        epoch = self._epoch_s
        t = rig.time
        if event is RigEvent.CLOCK:
            self._publish_clock(rig.tick_clock())
        elif event is RigEvent.EXPOSURE:
            if lockstep:
                self._wait_base(t)
            with self.lock:
                rig.expose()
        elif event is RigEvent.DELIVERY:
            frame = rig.deliver()
            stamp = stamp_ns(epoch, frame.exposure_s)
            self.outputs.image(stamp, frame)
            self.counters.images += 1
            if lockstep:
                self._wait_ack('image', stamp)
                # the oldest image still to come: the earliest pending exposure, or the next one
                self.acks.set_floor('image', stamp_ns(epoch, rig.oldest_frame_to_come()))
        else:
            if lockstep:
                self._wait_base(t)
            with self.lock:
                sample = rig.sample()
                self.coverage = sample.coverage
            stamp = stamp_ns(epoch, sample.joints.stamp_s)
            self.outputs.joint_state(stamp, sample.joints)
            self.outputs.ground_truth(stamp, sample.truth)
            self.counters.joint_states += 1
            if lockstep and cfg.lockstep_joint_states:
                self._wait_ack('joint_states', stamp)
                self.acks.set_floor('joint_states', stamp + 1)

    def _run(self) -> None:
        rig = self.rig
        cfg = self.config
        driver = self.driver
        written = np.zeros(2)
        self.pacer = pacer = Pacer(0.0, sleep=self._stop.wait)
        if not cfg.sim_time:
            # live: the stamps are wall time, so a held-up simulation catches up instead of re-anchoring (as
            # the rig emulator): re-anchored, its stamps fell further behind the wall clock at each stall
            # (real-time factor 0.7-0.95 at load 10-15) and the controller took its frames for late ones
            pacer.REANCHOR_S = math.inf
        while not self._stop.is_set():
            lockstep = cfg.lockstep and cfg.sim_time
            event = rig.due()
            while event is not None:
                self._handle(event, rig, lockstep)
                event = rig.due()
            if self._stop.is_set():
                break
            # Torque for the coming step: the safety layer's verdict at this instant.
            t = rig.time
            with self.lock:
                cfg = self.config
                torque, watchdog = self.safety.output(t, rig.plant.joint_angle)
                if self.active:
                    torque = self._dithered(t, torque, periodic=True)
                if self.active and not np.array_equal(torque, written):
                    driver.write_torque(torque)
                    written = torque
                elif not self.active:
                    written = np.zeros(2)
            if watchdog is WatchdogEvent.TRIPPED:
                last = self.safety.watchdog.last_command_time
                self.log.warning(
                    f'watchdog: no command for {self.safety.limits.command_timeout_s} s, torque set to zero '
                    f'(sim time {t:.6f} s, the last command at {last:.6f} s)')
            t_next = rig.next_event_time()
            pacer.rate = cfg.real_time_factor if cfg.sim_time else 1.0
            pacer.wait_until(t_next)
            with self.lock:
                rig.advance_to(t_next)
                self._t = t_next
