"""A wire with a delay and loss: two TAP devices (each in its own network namespace) bridged frame by frame.

This kernel has no ``netem`` qdisc, so a link's delay is made in user space: every Ethernet frame read
from one TAP device is written to the other ``delay`` seconds later (first in, first out per direction,
so the order on the wire is kept). With a delay of 0 the relay forwards at once (its own cost, about
0.1 ms a frame, is what a delay adds on top of the veth pair's). ``--loss P`` drops each frame going from A
to B with probability P (independently, as ``iptables -m statistic --mode random`` drops packets; a
datagram cut into IP fragments is lost when any of its frames is). ROS-free.

    python -m pantilt_tools.launch.tap_relay --delay-ms 5 [--loss 0.05] [--control] NS_A:TAP_A NS_B:TAP_B

The devices must exist (``ip netns exec NS ip tuntap add dev TAP mode tap``). The relay prints
``ready`` once both are open, then a line of counters when it stops (SIGTERM or SIGINT). With
``--control`` it reads commands on its standard input, one a line: ``loss P`` (the A → B loss from now
on) and ``count`` (it answers ``lost N``: the frames dropped by the loss so far).
"""

from __future__ import annotations

import argparse
import ctypes
import fcntl
import math
import os
import random
import select
import signal
import struct
import sys
import time
from collections import deque
from dataclasses import dataclass, field

_TUNSETIFF = 0x400454CA
_IFF_TAP = 0x0002
_IFF_NO_PI = 0x1000
_CLONE_NEWNET = 0x40000000
#: Largest frame read at once (a TAP frame is at most the MTU plus the Ethernet header).
_FRAME_MAX = 65536


class RelayError(RuntimeError):
    """A TAP device could not be opened (the message names it and the reason)."""


def enter_namespace(namespace: str) -> None:
    """Move this thread into the network namespace ``/run/netns/<namespace>`` (``setns``).

    Raises:
        RelayError: The namespace does not exist or ``setns`` was refused.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    try:
        fd = os.open(f'/run/netns/{namespace}', os.O_RDONLY)
    except OSError as exc:
        raise RelayError(f'{namespace}: {exc.strerror}') from exc
    try:
        if libc.setns(fd, _CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise RelayError(f'{namespace}: setns: {os.strerror(err)}')
    finally:
        os.close(fd)


def open_tap(namespace: str, name: str) -> int:
    """Open the existing TAP device ``name`` of ``namespace`` without packet information; its fd.

    Raises:
        RelayError: The namespace or the device cannot be opened.
    """
    enter_namespace(namespace)
    fd = os.open('/dev/net/tun', os.O_RDWR)
    try:
        fcntl.ioctl(fd, _TUNSETIFF, struct.pack('16sH', name.encode(), _IFF_TAP | _IFF_NO_PI))
    except OSError as exc:
        os.close(fd)
        raise RelayError(f'{namespace}:{name}: TUNSETIFF: {exc.strerror}') from exc
    os.set_blocking(fd, False)
    return fd


@dataclass
class Direction:
    """Frames in flight from one device to the other: (due time on the monotonic clock, frame)."""

    source: int
    sink: int
    queue: deque[tuple[float, bytes]] = field(default_factory=deque)
    frames: int = 0
    dropped: int = 0
    late_max_s: float = 0.0
    loss: float = 0.0
    lost: int = 0


def relay(fd_a: int, fd_b: int, delay_s: float, stop: list[bool], *, loss: float = 0.0,
          control: int | None = None, seed: int | None = None) -> tuple[Direction, Direction]:
    """Forward frames between the two devices, each ``delay_s`` after it was read, until ``stop[0]``.

    A frame the sink refuses (its interface is down) is dropped and counted, as a wire would lose it. A
    frame from A to B is lost with probability ``loss`` (counted apart). ``control``: a file descriptor
    to read commands from (``loss P``, ``count``; answers on standard output).

    Returns:
        Both directions' counters (a → b, b → a).
    """
    ab, ba = Direction(fd_a, fd_b, loss=loss), Direction(fd_b, fd_a)
    by_fd = {fd_a: ab, fd_b: ba}
    draw = random.Random(seed).random
    sources = [fd_a, fd_b] + ([control] if control is not None else [])
    pending = b''
    while not stop[0]:
        now = time.monotonic()
        due = [d.queue[0][0] for d in (ab, ba) if d.queue]
        timeout = max(0.0, min(due) - now) if due else 0.5
        try:
            readable, _, _ = select.select(sources, [], [], timeout)
        except InterruptedError:
            continue
        now = time.monotonic()
        for fd in readable:
            if fd == control:
                chunk = os.read(fd, 4096)
                if not chunk:      # the controlling process went away: no more commands
                    sources.remove(fd)
                    continue
                pending += chunk
                while b'\n' in pending:
                    line, pending = pending.split(b'\n', 1)
                    _command(line.decode(errors='replace'), ab)
                continue
            direction = by_fd[fd]
            while True:
                try:
                    frame = os.read(fd, _FRAME_MAX)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:   # the device went down under us
                    break
                if direction.loss > 0.0 and draw() < direction.loss:
                    direction.lost += 1
                    continue
                direction.queue.append((now + delay_s, frame))
        now = time.monotonic()
        for direction in (ab, ba):
            while direction.queue and direction.queue[0][0] <= now:
                due_t, frame = direction.queue.popleft()
                direction.late_max_s = max(direction.late_max_s, now - due_t)
                try:
                    os.write(direction.sink, frame)
                    direction.frames += 1
                except OSError:
                    direction.dropped += 1
    return ab, ba


def _command(line: str, lossy: Direction) -> None:
    """One control line: ``loss P`` or ``count``; anything else is answered with ``error: ...``."""
    words = line.split()
    if words[:1] == ['count'] and len(words) == 1:
        print(f'lost {lossy.lost}', flush=True)
        return
    if words[:1] == ['loss'] and len(words) == 2:
        try:
            value = float(words[1])
        except ValueError:
            value = math.nan
        if 0.0 <= value <= 1.0:
            lossy.loss = value
            print(f'loss {value}', flush=True)
            return
    print(f'error: {line.strip()!r}: expected "loss P" (0 <= P <= 1) or "count"', flush=True)


def _endpoint(text: str) -> tuple[str, str]:
    namespace, sep, name = text.partition(':')
    if not (sep and namespace and name):
        raise argparse.ArgumentTypeError(f'{text!r}: expected NAMESPACE:DEVICE')
    return namespace, name


def main(argv: list[str] | None = None) -> int:
    """Run the relay; 0 after a clean stop, 1 when a device cannot be opened."""
    parser = argparse.ArgumentParser(prog='tap_relay', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--delay-ms', type=float, default=0.0, help='one-way delay, ms (default 0)')
    parser.add_argument('--loss', type=float, default=0.0,
                        help='probability that a frame from A to B is dropped, 0..1 (default 0)')
    parser.add_argument('--control', action='store_true',
                        help='read "loss P" and "count" commands on standard input')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority (0: the default scheduler); a wire must not wait')
    parser.add_argument('a', type=_endpoint, metavar='NS_A:TAP_A')
    parser.add_argument('b', type=_endpoint, metavar='NS_B:TAP_B')
    args = parser.parse_args(argv)
    if not args.delay_ms >= 0.0:
        parser.error(f'--delay-ms: >= 0 expected, got {args.delay_ms}')
    if not 0.0 <= args.loss <= 1.0:
        parser.error(f'--loss: a probability in 0..1 expected, got {args.loss}')
    stop = [False]
    if args.priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        except OSError as exc:
            print(f'tap_relay: priority {args.priority}: {exc.strerror}; on the default scheduler',
                  file=sys.stderr, flush=True)

    def on_signal(signum: int, frame: object) -> None:
        stop[0] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        fd_a = open_tap(*args.a)
        fd_b = open_tap(*args.b)
    except RelayError as exc:
        print(f'tap_relay: {exc}', flush=True)
        return 1
    print('ready', flush=True)
    try:
        ab, ba = relay(fd_a, fd_b, args.delay_ms * 1e-3, stop, loss=args.loss,
                       control=sys.stdin.fileno() if args.control else None)
    finally:
        os.close(fd_a)
        os.close(fd_b)
    print(f'tap_relay: a->b {ab.frames} frames ({ab.dropped} dropped, {ab.lost} lost to --loss, latest '
          f'{ab.late_max_s * 1e3:.2f} ms '
          f'late), b->a {ba.frames} frames ({ba.dropped} dropped, latest {ba.late_max_s * 1e3:.2f} ms late)',
          file=sys.stderr, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
