"""An emulated DYNAMIXEL Protocol 2.0 bus on a pseudo-terminal, serving ``EmulatedServo``s.

The host opens the pty's slave (or the ``link`` symlink to it) as it would open ``/dev/ttyUSB0``. One
reader thread parses instruction packets and has ``instructions.execute`` run them on the servos.

Timing: bytes take 10 bits each at the host's line speed (read back from the pty's termios, so the servos
also go deaf when the host's baud rate is not their Baud Rate(8)). A status packet is written when the
instruction has been on the wire, the servo's Return Delay Time has passed and the status packet itself
has been on the wire; in a sync or bulk read each servo starts after the previous one's packet. An
optional ``usb_latency_s`` delays every delivery as an FTDI latency timer would. The serving thread sleeps
until each due time with a timer slack of 1 ns (``PR_SET_TIMERSLACK``; real-time threads have none): 20 µs
late at the median, 50 µs at p99 on the 2-core machines. Spinning the last 200 µs had cost the HIL graph's
bus thread 4–7 % of a core (25.5 % → 18.5–21.7 %, docs/hardware.md, fifth series) for a precision no USB
adapter (125 µs frames at best) would keep.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import queue
import random
import select
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from pantilt_runtime.this_thread import name_this_thread, sharpen_this_threads_timers

from pantilt_hw.dynamixel import protocol as proto
from pantilt_hw.dynamixel.control_table import BAUD_RATE_CODES, HardwareError
from pantilt_hw.dynamixel.protocol import BROADCAST_ID, Packet
from pantilt_hw.emulator.instructions import execute
from pantilt_hw.emulator.servo import EmulatedServo

_LOG = logging.getLogger(__name__)
LATE_S = 1e-3     # a status packet written this long after its due time counts as late, s
_SPEEDS = {getattr(termios, f'B{rate}'): rate for rate in
           (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1_000_000, 1_152_000,
            2_000_000, 2_500_000, 3_000_000, 3_500_000, 4_000_000) if hasattr(termios, f'B{rate}')}


class BusError(RuntimeError):
    """A bus that cannot be set up or an impossible request."""


class LogEntry(NamedTuple):
    """One instruction packet as it reached the pty."""

    time_s: float
    packet: Packet


@dataclass(frozen=True)
class BusCounters:
    """Counts since the bus started.

    Attributes:
        packets: valid instruction packets received.
        crc_errors: received packets with a bad CRC (dropped).
        discarded_bytes: received bytes that were no packet.
        replies: status packets written.
        dropped: status packets withheld by ``drop_fraction``.
        corrupted: status packets sent with a flipped bit by ``corrupt_fraction``.
        ignored: instructions nobody heard (a stall, or no servo at the host's baud rate).
        overflowed: status packets lost because the host does not read.
        late: status packets written more than ``LATE_S`` after their due time (the emulator's own
            timing failed: its thread did not run in time).
        late_max_ms: the latest a status packet was written after its due time, ms.
        poll_gap_max_ms: the longest the serving thread went between two polls of the pty, ms (it polls
            at least every 2 ms while it runs).
    """

    packets: int = 0
    crc_errors: int = 0
    discarded_bytes: int = 0
    replies: int = 0
    dropped: int = 0
    corrupted: int = 0
    ignored: int = 0
    overflowed: int = 0
    late: int = 0
    late_max_ms: float = 0.0
    poll_gap_max_ms: float = 0.0


class PacketLog:
    """A bounded, thread-safe log of the instruction packets that reached the pty."""

    def __init__(self, maxlen: int = 10_000) -> None:
        """Keep the last ``maxlen`` entries."""
        self._entries: deque[LogEntry] = deque(maxlen=maxlen)
        self._appended = 0
        self._changed = threading.Condition()

    def append(self, time_s: float, packet: Packet) -> None:
        """Record a packet received at ``time_s`` (time.monotonic) and wake the waiters."""
        with self._changed:
            self._entries.append(LogEntry(time_s, packet))
            self._appended += 1
            self._changed.notify_all()

    def entries(self) -> list[LogEntry]:
        """A snapshot, oldest first."""
        with self._changed:
            return list(self._entries)

    def __iter__(self) -> Iterator[LogEntry]:
        """Iterate over a snapshot."""
        return iter(self.entries())

    def __len__(self) -> int:
        """Entries held."""
        with self._changed:
            return len(self._entries)

    def clear(self) -> None:
        """Forget every entry."""
        with self._changed:
            self._entries.clear()

    def wait_for(self, predicate: Callable[[Packet], bool], timeout_s: float,
                 since: float = float('-inf')) -> LogEntry | None:
        """Block until a packet received at or after ``since`` satisfies ``predicate``.

        Returns:
            The first such entry, or None after ``timeout_s`` seconds.
        """
        deadline = time.monotonic() + timeout_s
        with self._changed:
            examined = self._appended - len(self._entries)   # running index of the oldest entry held
            while True:
                first = self._appended - len(self._entries)
                for index in range(max(examined, first), self._appended):
                    entry = self._entries[index - first]
                    if entry.time_s >= since and predicate(entry.packet):
                        return entry
                examined = self._appended
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._changed.wait(left)


class EmulatedBus:
    """X-series servos on a pseudo-terminal, served by one thread.

    Args:
        servos: the servos on the bus.
        baud_rate: the pty's initial line speed and the wire-time rate when the host's cannot be read.
        link: a symlink made to the pty's slave (replaced if it is a symlink, refused if it is a file);
            removed on close.
        usb_latency_s: added to every status packet's delivery, s.
        seed: of the fault injection's random numbers.
        log_size: entries ``packet_log`` keeps.
        idle_reset_s: a partial packet is dropped after this long without bytes, s.
    """

    def __init__(self, servos: Iterable[EmulatedServo], *, baud_rate: int = 1_000_000,
                 link: Path | str | None = None, usb_latency_s: float = 0.0, seed: int = 0,
                 log_size: int = 10_000, idle_reset_s: float = 0.010) -> None:
        """Open the pty and start serving."""
        self._servos = list(servos)
        ids = [servo.id for servo in self._servos]
        if len(set(ids)) != len(ids):
            raise BusError(f'servos: IDs {ids} are not unique')
        if baud_rate not in BAUD_RATE_CODES.values():
            raise BusError(f'baud_rate: {baud_rate} is not one of {sorted(BAUD_RATE_CODES.values())}')
        if usb_latency_s < 0:
            raise BusError(f'usb_latency_s: {usb_latency_s} is negative')
        self.baud_rate = baud_rate
        self.usb_latency_s = usb_latency_s
        self.link = Path(link) if link is not None else None
        if self.link is not None and self.link.exists() and not self.link.is_symlink():
            raise BusError(f'link: {self.link} exists and is not a symlink; refusing to replace it')
        self.packet_log = PacketLog(log_size)
        self._idle_reset_s = idle_reset_s
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._counts = BusCounters()
        self._drop = 0.0
        self._corrupt = 0.0
        self._stall_until = 0.0
        self._parser = proto.PacketParser()
        self._master: int | None = None
        self._slave: int | None = None
        self.slave_name = ''
        self._commands: queue.Queue[tuple[Callable[[], None], threading.Event]] = queue.Queue()
        self._wake_r, self._wake_w = os.pipe()
        self._closing = False
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name='dxl-emulated-bus', daemon=True)
        self._thread.start()

    # ---- public API ----------------------------------------------------------------------------------

    @property
    def servos(self) -> dict[int, EmulatedServo]:
        """The servos by their present ID."""
        return {servo.id: servo for servo in self._servos}

    @property
    def thread_native_id(self) -> int | None:
        """The serving thread's native id (for its scheduling priority)."""
        return self._thread.native_id

    @property
    def port_name(self) -> str:
        """What the host opens: the link if there is one, else the slave's name."""
        return str(self.link) if self.link is not None else self.slave_name

    @property
    def drop_fraction(self) -> float:
        """Fraction of status packets withheld (the instruction is still executed)."""
        return self._drop

    @drop_fraction.setter
    def drop_fraction(self, value: float) -> None:
        self._drop = self._fraction('drop_fraction', value)

    @property
    def corrupt_fraction(self) -> float:
        """Fraction of status packets sent with one bit flipped after the header (their CRC fails)."""
        return self._corrupt

    @corrupt_fraction.setter
    def corrupt_fraction(self, value: float) -> None:
        self._corrupt = self._fraction('corrupt_fraction', value)

    @staticmethod
    def _fraction(name: str, value: float) -> float:
        if not 0.0 <= value <= 1.0:
            raise BusError(f'{name}: {value} is outside 0 … 1')
        return float(value)

    def stall(self, seconds: float) -> None:
        """For ``seconds`` the line is dead: instructions reach the pty (and the log), no servo hears them."""
        with self._lock:
            self._stall_until = time.monotonic() + seconds

    def raise_hardware_error(self, servo_id: int, flags: HardwareError) -> None:
        """Latch a hardware error on one servo."""
        self._servo(servo_id).raise_hardware_error(flags)

    def set_temperature(self, servo_id: int, temperature_c: int) -> None:
        """Set one servo's temperature, °C (above its limit it latches OVERHEATING)."""
        self._servo(servo_id).set_temperature(temperature_c)

    def counters(self) -> BusCounters:
        """A snapshot of the counters."""
        with self._lock:
            return self._counts

    def vanish(self) -> None:
        """Close the pty and remove the link: the host's port fails as with an unplugged USB adapter."""
        self._in_thread(self._close_pty)

    def reappear(self) -> None:
        """Open a new pty and point the link at it (the servos kept their state)."""
        def reopen() -> None:
            if self._master is not None:
                raise BusError('reappear: the bus has not vanished')
            self._open_pty()
        self._in_thread(reopen)

    @property
    def vanished(self) -> bool:
        """True between ``vanish`` and ``reappear``."""
        return self._master is None

    def close(self) -> None:
        """Stop the thread and close every fd; remove the link."""
        if self._closing:
            return
        self._closing = True
        os.write(self._wake_w, b'x')
        self._thread.join(timeout=5.0)
        self._close_pty()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def __enter__(self) -> EmulatedBus:
        """Serve in a with block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close on leaving the with block."""
        self.close()

    # ---- the pty -------------------------------------------------------------------------------------

    def _servo(self, servo_id: int) -> EmulatedServo:
        servo = self.servos.get(servo_id)
        if servo is None:
            raise BusError(f'servo_id: no servo {servo_id} on the bus (IDs {sorted(self.servos)})')
        return servo

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        attrs = termios.tcgetattr(slave)
        speed = next(code for code, rate in _SPEEDS.items() if rate == self.baud_rate) \
            if self.baud_rate in _SPEEDS.values() else attrs[5]
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.slave_name = os.ttyname(slave)
        self._parser.discard_partial()
        if self.link is not None:
            temporary = self.link.with_name(self.link.name + '.new')
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
            os.symlink(self.slave_name, temporary)
            os.replace(temporary, self.link)

    def _close_pty(self) -> None:
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None

    def _in_thread(self, command: Callable[[], None]) -> None:
        if self._closing or not self._thread.is_alive():
            raise BusError('bus: closed')
        done = threading.Event()
        failure: list[BaseException] = []

        def run() -> None:
            try:
                command()
            except BaseException as error:
                failure.append(error)
        self._commands.put((run, done))
        os.write(self._wake_w, b'x')
        if not done.wait(5.0):
            raise BusError('bus: the serving thread did not answer')
        if failure:
            raise failure[0]

    def _host_baud(self) -> int | None:
        try:
            return _SPEEDS.get(termios.tcgetattr(self._slave)[5])
        except (termios.error, TypeError):
            return None

    def _count(self, **increments: int) -> None:
        with self._lock:
            values = {name: getattr(self._counts, name) + n for name, n in increments.items()}
            self._counts = dataclasses.replace(self._counts, **values)

    def _note_max(self, name: str, value_ms: float) -> None:
        with self._lock:
            if value_ms > getattr(self._counts, name):
                self._counts = dataclasses.replace(self._counts, **{name: round(value_ms, 3)})

    # ---- the serving thread --------------------------------------------------------------------------

    def _run(self) -> None:
        name_this_thread()
        sharpen_this_threads_timers()
        last_rx = time.monotonic()
        last_poll: float | None = None
        while not self._closing:
            while not self._commands.empty():
                command, done = self._commands.get()
                command()
                done.set()
            watched = [self._wake_r] + ([self._master] if self._master is not None else [])
            if self._master is None:
                last_poll = None          # vanished: no pty to poll
            elif last_poll is not None:
                self._note_max('poll_gap_max_ms', (time.monotonic() - last_poll) * 1e3)
            ready, _, _ = select.select(watched, [], [], 0.002)
            last_poll = time.monotonic()
            polled = self._servo_times()  # nothing unread had arrived by then: the watchdogs are judged at it
            if self._wake_r in ready:
                os.read(self._wake_r, 512)
            if self._master is None or self._master not in ready:
                self._tick_servos(polled)
                if self._parser.pending and time.monotonic() - last_rx > self._idle_reset_s:
                    self._parser.discard_partial()
                continue
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, OSError):
                self._tick_servos(polled)
                continue
            last_rx = time.monotonic()
            served = self._servo_times()
            crc_before, discarded_before = self._parser.crc_errors, self._parser.discarded_bytes
            packets = self._parser.feed(data)
            self._count(crc_errors=self._parser.crc_errors - crc_before,
                        discarded_bytes=self._parser.discarded_bytes - discarded_before)
            for packet in packets:
                if not packet.is_status:
                    try:
                        self._serve(packet, last_rx)
                    except Exception:  # keep serving: a dead bus thread would hang every host
                        _LOG.exception('emulated bus: serving %s failed', packet)
            self._tick_servos(served)

    def _servo_times(self) -> list[float]:
        return [servo.now() for servo in self._servos]

    def _tick_servos(self, times: list[float]) -> None:
        """Judge the Bus Watchdogs at ``times`` (each servo's clock), by which what had arrived was read.

        Not at the time of the call: a thread descheduled between its poll and this call would see the
        silence of its own stall, not the host's (whose packets wait unread meanwhile).
        """
        for servo, now in zip(self._servos, times):
            servo.tick(now)
            servo.note_drive(now)     # a tripped watchdog stops the current from then on

    def _serve(self, packet: Packet, received_s: float) -> None:
        self.packet_log.append(received_s, packet)
        self._count(packets=1)
        host_baud = self._host_baud()
        listening = [s for s in self._servos if host_baud is None or s.baud_rate == host_baud]
        addressed = [s for s in listening if packet.id in (s.id, BROADCAST_ID)]
        with self._lock:
            stalled = time.monotonic() < self._stall_until
        if stalled or not addressed:
            self._count(ignored=1)
            return
        for servo in addressed:
            servo.note_instruction()
        replies = execute(packet, addressed)
        for servo in addressed:
            servo.note_drive()        # a Goal Current acts from its arrival, not the next physics step
        rate = host_baud or self.baud_rate
        bus_s = received_s + proto.wire_time_s(len(proto.encode(packet)), rate)
        for servo, frame in replies:
            bus_s += servo.return_delay_s + proto.wire_time_s(len(frame), rate)
            self._deliver(frame, bus_s + self.usb_latency_s)

    def _deliver(self, frame: bytes, at_s: float) -> None:
        with self._lock:
            drop = self._rng.random() < self._drop
            corrupt = not drop and self._rng.random() < self._corrupt
            bit = self._rng.randrange(8 * (len(frame) - 8))
        if drop:
            self._count(dropped=1)
            return
        if corrupt:
            flipped = bytearray(frame)
            flipped[8 + bit // 8] ^= 1 << (bit % 8)
            frame = bytes(flipped)
        if (left := at_s - time.monotonic()) > 0:
            time.sleep(left)
        late_s = time.monotonic() - at_s
        if late_s > LATE_S:
            self._note_max('late_max_ms', late_s * 1e3)
        # counted before the host can see the reply and read the counters
        self._count(replies=1, corrupted=int(corrupt), late=int(late_s > LATE_S))
        try:
            os.write(self._master, frame)
        except OSError as error:
            overflowed = int(isinstance(error, BlockingIOError))
            self._count(replies=-1, corrupted=-int(corrupt), overflowed=overflowed)
