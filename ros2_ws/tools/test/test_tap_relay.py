"""The TAP relay's forwarding, random loss and control commands, on socket pairs (no TAP, no root)."""

from __future__ import annotations

import os
import socket
import threading
import time

from pantilt_tools.launch import tap_relay


def _pair() -> tuple[socket.socket, socket.socket]:
    """(the relay's end, the test's end): datagram boundaries kept, as a TAP device keeps frames."""
    relay_end, test_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    relay_end.setblocking(False)
    return relay_end, test_end


def _run_relay(fd_a: int, fd_b: int, stop: list[bool], out: dict, **kwargs) -> threading.Thread:
    def target() -> None:
        out['directions'] = tap_relay.relay(fd_a, fd_b, 0.0, stop, **kwargs)
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread


def _receive(sock: socket.socket, quiet_s: float = 0.3) -> list[bytes]:
    sock.settimeout(quiet_s)
    got = []
    try:
        while True:
            got.append(sock.recv(2048))
    except TimeoutError:
        return got


def test_frames_from_a_to_b_are_lost_at_random_at_the_given_rate_and_none_the_other_way():
    (a_relay, a_test), (b_relay, b_test) = _pair(), _pair()
    stop, out = [False], {}
    thread = _run_relay(a_relay.fileno(), b_relay.fileno(), stop, out, loss=0.25, seed=7)
    received: dict[str, list[bytes]] = {}
    reader = threading.Thread(target=lambda: received.setdefault('b', _receive(b_test, 1.0)), daemon=True)
    reader.start()               # read while sending: a full socket buffer would drop frames
    try:
        for k in range(2000):
            a_test.send(k.to_bytes(2, 'big'))
            if k % 50 == 49:
                time.sleep(0.005)
        reader.join(timeout=10.0)
        got_b = received['b']
        for k in range(200):
            b_test.send(k.to_bytes(2, 'big'))
        got_a = _receive(a_test)
    finally:
        stop[0] = True
        thread.join(timeout=5.0)
    ab, ba = out['directions']
    assert ab.dropped == 0 and ab.lost + len(got_b) == 2000 and ab.frames == len(got_b)
    assert 400 <= ab.lost <= 600                 # 25 % of 2000 = 500, about ±4.6 standard deviations
    assert [int.from_bytes(f, 'big') for f in got_b] == sorted(int.from_bytes(f, 'big') for f in got_b)
    assert len(got_a) == 200 and ba.lost == 0    # only what enters B's side is lossy


def test_control_lines_set_the_loss_and_count_what_it_dropped(capfd):
    (a_relay, a_test), (b_relay, b_test) = _pair(), _pair()
    read_end, write_end = os.pipe()
    stop, out = [False], {}
    thread = _run_relay(a_relay.fileno(), b_relay.fileno(), stop, out, control=read_end, seed=1)
    try:
        os.write(write_end, b'loss 1.0\n')
        deadline = time.monotonic() + 5.0
        while 'loss 1.0' not in capfd.readouterr().out:
            assert time.monotonic() < deadline, 'no answer to "loss 1.0"'
            time.sleep(0.01)
        for k in range(10):
            a_test.send(bytes([k]))
        assert _receive(b_test) == []
        os.write(write_end, b'count\nloss 0\nloss 2\nbogus\n')
        lines: list[str] = []
        while len(lines) < 4:
            assert time.monotonic() < deadline + 5.0, f'answers: {lines}'
            lines += capfd.readouterr().out.splitlines()
            time.sleep(0.01)
        a_test.send(b'through')
        assert _receive(b_test) == [b'through']
    finally:
        stop[0] = True
        thread.join(timeout=5.0)
        os.close(write_end)
        os.close(read_end)
    assert lines[:2] == ['lost 10', 'loss 0.0']
    assert lines[2].startswith('error:') and lines[3].startswith('error:')   # out of range, unknown
