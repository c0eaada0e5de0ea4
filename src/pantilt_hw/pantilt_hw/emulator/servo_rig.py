"""The physical rig behind an emulated servo bus: the simulated rig's physics driven by the servos' currents.

One :class:`~pantilt_hw.rig.SimulatedRig` (the plant of eq. 1, the camera and its target, the base motion:
the same objects the ``sim`` backend steps) stands for the pan/tilt mechanism; two
:class:`~pantilt_hw.emulator.servo.EmulatedServo` stand for the X-series servos on its joints. Every
integration step :class:`ServoRig`:

- applies ``τ_k = direction_k · K_t,k · I_k`` (N·m) to the plant over the step just ended, stretch by
  stretch as the current I_k the servo drove changed during it (Goal Current within the Current Limit; zero
  with torque off, a tripped Bus Watchdog or a latched shutdown), each value from the instant its packet
  arrived (``EmulatedServo.take_drive_segments``; the stretches on a grid of ``SUBSTEPS`` per step): a real
  servo's current loop follows a new Goal Current within its own cycle, so a current the host writes 1 ms
  into a 2 ms step acts for the last 1 ms of it, not from the next step, nor as a mean over the whole step
  (a host that dithers its codes relies on each acting when and as long as it was written);
- writes what each servo's sensors read back into its control table: Present Position (4096 per turn,
  multi-turn, ``zero_position_lsb`` at joint angle 0), Present Velocity (0.229 rev/min per LSB) and Present
  Current (the plant's applied torque, after the actuator lag, over ``K_t``), from the plant's measured
  joints — so the encoder's and the tachometer's resolutions are the rig's ``rvdt_resolution_rad`` and
  ``rate_resolution_rad_s`` (``rigs.RIGS['dynamixel-xm430']`` sets them to one LSB each).

ROS-free: :mod:`pantilt_hw.emulator.rig_emulator_node` wraps it, publishing the camera frames and the ground
truth the rig produces, and feeding it the base motion.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pantilt_hw.dynamixel.control_table import POSITION_LSB_RAD, VELOCITY_LSB_RAD_S
from pantilt_hw.emulator.servo import EmulatedServo
from pantilt_hw.rig import Frame, GroundTruth, Pacer, RigEvent, SimulatedRig

__all__ = ['RigOutputs', 'ServoMounting', 'ServoRig', 'ServoRigError']


#: A physics step is cut where a servo's current changed, on a grid of this many parts of the step (for a
#: 2 ms step, 50 µs): each stretch integrated exactly with its own current, so that where in the step a
#: code changed counts (the mean over the step, held for all of it, moved the joint by up to 0.5 µrad a
#: step for one code: a drift the loop saw as a torque error at low frequency; docs/hardware.md).
SUBSTEPS = 40


def _value_at(segments: list[tuple[float, float]], x: float) -> float:
    """The value of piecewise-constant ``segments`` ((share, value) in order) at ``x`` in [0, 1]."""
    edge = 0.0
    for share, value in segments:
        edge += share
        if x < edge:
            return value
    return segments[-1][1]


class ServoRigError(ValueError):
    """A mounting that does not fit the servos, or a step the rig cannot take."""


@dataclass(frozen=True)
class ServoMounting:
    """How the two servos sit on the rig's joints [pan, tilt].

    Attributes:
        ids: servo IDs on the bus [pan, tilt].
        torque_constant_nm_per_a: the servos' true K_t (what the rig does, not what a driver assumes),
            N·m/A (None: each servo model's datasheet value).
        direction: joint angle = direction · (position − zero) · 2π/4096; each ±1.
        zero_position_lsb: Present Position at joint angle 0, LSB (2048: mid-turn, so the joint's travel stays
            within one turn).
    """

    ids: tuple[int, int] = (1, 2)
    torque_constant_nm_per_a: tuple[float, float] | None = None
    direction: tuple[int, int] = (1, 1)
    zero_position_lsb: tuple[int, int] = (2048, 2048)

    def __post_init__(self) -> None:
        """Refuse values with no meaning."""
        if len(self.ids) != 2 or self.ids[0] == self.ids[1] or not all(0 <= i <= 252 for i in self.ids):
            raise ServoRigError(f'ids: two different IDs 0-252 expected, got {self.ids!r}')
        if len(self.direction) != 2 or any(d not in (1, -1) for d in self.direction):
            raise ServoRigError(f'direction: each entry must be +1 or -1, got {self.direction!r}')
        kt = self.torque_constant_nm_per_a
        if kt is not None and (len(kt) != 2 or not all(math.isfinite(k) and k > 0.0 for k in kt)):
            raise ServoRigError(f'torque_constant_nm_per_a: two positive values (N·m/A) expected, got {kt!r}')
        if len(self.zero_position_lsb) != 2:
            raise ServoRigError(f'zero_position_lsb: two values expected, got {self.zero_position_lsb!r}')


class RigOutputs(Protocol):
    """Where :meth:`ServoRig.run` hands what the rig produces (stamps in the rig's seconds)."""

    def frame(self, frame: Frame) -> None:
        """A camera frame at its delivery instant."""

    def ground_truth(self, truth: GroundTruth) -> None:
        """The simulator's truth at a sample instant."""


class ServoRig:
    """The simulated rig's physics with two emulated servos on its joints (see the module docstring).

    Thread-safe: :attr:`lock` guards the rig (the base motion arrives from another thread).

    Args:
        rig: the mechanism, camera and base motion (its own time, from 0).
        servos: the servos by ID (the bus's ``servos``); those of ``mounting.ids`` drive the joints.
        mounting: how they sit on the joints.

    Raises:
        ServoRigError: a servo of ``mounting.ids`` is missing.
    """

    def __init__(self, rig: SimulatedRig, servos: Mapping[int, EmulatedServo],
                 mounting: ServoMounting | None = None) -> None:
        """Couple them; the servos read the rig at rest."""
        self.rig = rig
        self.mounting = mounting if mounting is not None else ServoMounting()
        missing = [i for i in self.mounting.ids if i not in servos]
        if missing:
            raise ServoRigError(f'ids: no emulated servo with ID {missing[0]} (have {sorted(servos)})')
        self.servos = tuple(servos[i] for i in self.mounting.ids)
        kt = self.mounting.torque_constant_nm_per_a
        self.torque_constant = np.array(
            kt if kt is not None else [s.model.torque_constant_nm_per_a for s in self.servos], dtype=float)
        self.current_lsb_a = np.array([s.model.current_lsb_a for s in self.servos], dtype=float)
        self.direction = np.array(self.mounting.direction, dtype=float)
        self.zero = np.array(self.mounting.zero_position_lsb, dtype=float)
        self.lock = threading.Lock()
        self.torque = np.zeros(2)
        self.steps = 0
        self.pacer: Pacer | None = None     # the wall-clock pacer of :meth:`run` (its ``overruns``)
        with self.lock:
            self._update_servos()

    # -- one step -----------------------------------------------------------------------------------
    def _torque_segments(self, until: float | None) -> list[tuple[float, np.ndarray]]:
        """(share of the step, joint torque [pan, tilt] N·m) per stretch both servos' currents held."""
        # the bus thread judges the Bus Watchdog (EmulatedBus), not this one: see drive_current_lsb
        per_servo = [s.take_drive_segments(until) for s in self.servos]
        scale = self.direction * self.torque_constant * self.current_lsb_a
        edges = {0.0, 1.0}
        for segments in per_servo:
            edges.update(itertools.accumulate(share for share, _ in segments[:-1]))
        # the step's stretches on a grid of 1/SUBSTEPS of it: the plant's exact steps stay few distinct ones
        grid = sorted({round(e * SUBSTEPS) for e in edges})
        out = []
        for lo, hi in itertools.pairwise(grid):
            mid = (lo + hi) / 2.0 / SUBSTEPS
            codes = np.array([_value_at(segs, mid) for segs in per_servo])
            out.append(((hi - lo) / SUBSTEPS, scale * codes))
        return out

    def _update_servos(self, wall_s: float | None = None) -> None:
        joints = self.rig.read_joints()
        position = self.zero + self.direction * joints.position / POSITION_LSB_RAD
        velocity = self.direction * joints.velocity / VELOCITY_LSB_RAD_S
        current = self.direction * joints.effort / (self.torque_constant * self.current_lsb_a)
        plant = self.rig.plant
        # the encoder itself is read at each READ's instant, from the true angle and rate at this step
        exact = self.zero + self.direction * plant.joint_angle / POSITION_LSB_RAD
        rate = self.direction * plant.joint_rate / POSITION_LSB_RAD
        for k, servo in enumerate(self.servos):
            servo.set_present(round(position[k]), round(velocity[k]), round(current[k]),
                              position_exact_lsb=exact[k], position_rate_lsb_s=rate[k], at_s=wall_s)

    def step(self, outputs: RigOutputs, wall_s: float | None = None) -> float:
        """Handle what is due now and latch the servos' present values; the instant of the next event.

        Args:
            outputs: where frames and ground truth go.
            wall_s: the rig's instant now on the servos' clock, s (None: now): from it the encoders are
                read at each READ's own instant.

        Returns:
            The rig's new instant, s.
        """
        rig = self.rig
        with self.lock:
            event = rig.due()
            while event is not None:
                if event is RigEvent.EXPOSURE:
                    rig.expose()
                elif event is RigEvent.DELIVERY:
                    outputs.frame(rig.deliver())
                elif event is RigEvent.SAMPLE:
                    outputs.ground_truth(rig.sample().truth)
                else:
                    rig.tick_clock()
                event = rig.due()
            self._update_servos(wall_s)
            t_next = rig.next_event_time()
        return t_next

    def advance_to(self, t: float, wall_s: float | None = None) -> None:
        """Integrate the rig up to ``t`` (s), stretch by stretch with the torque the servos drove meanwhile.

        Called when the step has passed, so the servos' currents over it are known; ``torque`` is then the
        last stretch's.

        Args:
            t: the rig's time at the end of the step, s.
            wall_s: that instant on the servos' clock (s); None: now (a physics thread catching up after a
                stall passes it, so that each step gets the currents of its own span).
        """
        with self.lock:
            start = self.rig.time
            done = 0.0
            for share, torque in self._torque_segments(wall_s):
                done += share
                self.torque = torque
                self.rig.set_torque(torque)
                self.rig.advance_to(start + (t - start) * done if done < 1.0 - 1e-12 else t)
            self.steps += 1

    def run(self, outputs: RigOutputs, stop: threading.Event, rate: float = 1.0,
            clock: Callable[[], float] = time.monotonic,
            on_start: Callable[[], object] | None = None) -> None:
        """Step the rig at ``rate`` × the wall clock until ``stop`` is set (the emulator's physics thread).

        ``on_start`` is called at the instant that is the rig's time 0 on the wall clock (the pacer's
        anchor).
        """
        pacer = self.pacer = Pacer(rate, sleep=stop.wait, clock=clock)
        same_clock = all(servo.clock is clock for servo in self.servos)
        # Never re-anchor: the rig's time is the wall clock's (its stamps and the base motion are on it), so
        # a physics thread held up catches up (exact ZOH steps, at once) instead of running late from then
        # on. A re-anchor at start-up under load had left every image 260 ms older than its stamp said.
        pacer.REANCHOR_S = math.inf
        if on_start is not None:
            on_start()
        while not stop.is_set():
            t_next = self.step(outputs, pacer.wall_time(self.rig.time) if same_clock else None)
            pacer.wait_until(t_next)
            time.sleep(0)    # let the bus thread have the GIL between two steps, also while catching up
            if stop.is_set():
                break
            self.advance_to(t_next, pacer.wall_time(t_next) if same_clock else None)
