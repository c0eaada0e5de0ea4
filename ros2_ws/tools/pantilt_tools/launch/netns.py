"""Two network namespaces joined by one link: the graph split over two "hosts" on one machine.

``TwoHosts`` creates a namespace for the rig side (hardware, tracker, disturbance) and one for the
controller, joins them by a link and removes everything again (namespaces, link, rules) on exit, also
after an error. The link is a veth pair, or, with a delay, two TAP devices bridged by
``pantilt_tools.launch.tap_relay`` (a process that holds every frame for the delay: this kernel has no
``netem``). Loss is an ``iptables`` statistic match on what enters the controller's namespace, or, where
``iptables`` is missing (or ``loss_via='relay'``), the relay dropping frames into that namespace at
random. The link can be cut (both ends down: carrier lost) and healed.

Names carry a tag (default: this process's pid) so that two runs never collide: namespaces
``pantilt-<tag>-hw`` and ``pantilt-<tag>-ctl``, interfaces ``pantilt-<tag>h`` and ``pantilt-<tag>c``
(15 characters at most, the kernel's limit; pids here are below 32768). Needs root (``CAP_NET_ADMIN``)
and ``ip`` (iproute2); loss uses ``iptables`` where it is installed. ``missing_requirements`` names what is
missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

#: The link's /24 (private; it exists only inside the two namespaces, so it cannot clash with the host's).
SUBNET = '10.231.77'
HARDWARE_HOST = 1
CONTROLLER_HOST = 2
#: Interface names are at most 15 characters (IFNAMSIZ - 1).
_IFNAMSIZ = 15
_RELAY_START_TIMEOUT_S = 10.0


class NetnsError(RuntimeError):
    """A namespace, link or rule could not be made (the message names the command and its error)."""


def _run(cmd: list[str], *, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if check and result.returncode != 0:
        detail = (result.stderr or result.stdout).strip().splitlines()
        raise NetnsError(f'{" ".join(cmd)}: {detail[-1] if detail else f"exit {result.returncode}"}')
    return result


def missing_requirements(*, iptables: bool = False) -> list[str]:
    """What this machine lacks for ``TwoHosts`` (empty when it can run).

    Args:
        iptables: Also require ``iptables`` (loss on the link).

    Returns:
        One reason per missing piece (not root, no ``ip``, network namespaces refused, no ``iptables``).
    """
    reasons = []
    if os.geteuid() != 0:
        reasons.append('not root: network namespaces and links need CAP_NET_ADMIN')
    if shutil.which('ip') is None:
        reasons.append('no ip command (iproute2)')
    if iptables and shutil.which('iptables') is None:
        reasons.append('no iptables (Debian: apt-get install iptables)')
    if not reasons:
        probe = f'pantilt-{os.getpid()}-probe'
        result = _run(['ip', 'netns', 'add', probe], check=False)
        if result.returncode != 0:
            reasons.append(f'ip netns add refused: {result.stderr.strip()}')
        else:
            _run(['ip', 'netns', 'del', probe], check=False)
    return reasons


@dataclass(frozen=True)
class LinkCounters:
    """Bytes and packets through one end of the link since it was made."""

    rx_bytes: int
    tx_bytes: int
    rx_packets: int
    tx_packets: int


class TwoHosts:
    """Two network namespaces joined by a link (a context manager: ``__exit__`` removes everything).

    Args:
        tag: Distinguishes this pair's names from another run's (default: the pid).
        delay_s: One-way delay of the link, s; above 0 the link is two TAP devices bridged by the
            delaying relay instead of a veth pair.
        relay_log: Where the relay's own lines go (default: this process's stderr).
        relay_priority: SCHED_FIFO priority of the relay (0: the default scheduler, where a busy host's
            load holds frames up: 5 ms asked, 23 ms median and 217 ms at worst seen on 2 loaded cores).
        loss_via: ``'iptables'`` (a statistic match), ``'relay'`` (the link is the relay, which drops the
            frames), or ``'auto'``: iptables where it is installed, else the relay.

    Raises:
        NetnsError: On a tag too long for an interface name, a negative delay, or (``create``) a command
            that fails; whatever was made before is removed again.
    """

    def __init__(self, tag: str | int | None = None, *, delay_s: float = 0.0,
                 relay_log: Path | None = None, relay_priority: int = 0, loss_via: str = 'auto') -> None:
        self.tag = str(os.getpid() if tag is None else tag)
        if not delay_s >= 0.0:
            raise NetnsError(f'delay_s: >= 0 expected, got {delay_s!r}')
        if loss_via not in ('auto', 'iptables', 'relay'):
            raise NetnsError(f"loss_via: 'auto', 'iptables' or 'relay' expected, got {loss_via!r}")
        if loss_via == 'auto':
            loss_via = 'iptables' if shutil.which('iptables') is not None else 'relay'
        self.loss_via = loss_via
        self.delay_s = float(delay_s)
        self.hardware_ns = f'pantilt-{self.tag}-hw'
        self.controller_ns = f'pantilt-{self.tag}-ctl'
        self.hardware_if = f'pantilt-{self.tag}h'
        self.controller_if = f'pantilt-{self.tag}c'
        if len(self.hardware_if) > _IFNAMSIZ:
            raise NetnsError(f'tag: {self.tag!r} makes interface names longer than {_IFNAMSIZ} characters')
        self.hardware_addr = f'{SUBNET}.{HARDWARE_HOST}'
        self.controller_addr = f'{SUBNET}.{CONTROLLER_HOST}'
        self._relay_log = relay_log
        self._relay_priority = int(relay_priority)
        self._relay: subprocess.Popen | None = None
        self._relay_out = None
        self._made: list[str] = []
        self._loss = 0.0
        self._dropped = 0   # by the loss rules flushed so far

    @property
    def kind(self) -> str:
        """``'veth'`` or ``'relay'`` (TAP devices and the relay: for a delay, or for the loss)."""
        return 'relay' if self.delay_s > 0.0 or self.loss_via == 'relay' else 'veth'

    @property
    def loss(self) -> float:
        """The probability with which a packet entering the controller's namespace is dropped."""
        return self._loss

    def exec_prefix(self, namespace: str) -> list[str]:
        """The command prefix that runs a program in ``namespace`` (``ip netns exec NS``)."""
        return ['ip', 'netns', 'exec', namespace]

    # -- making and removing ----------------------------------------------------------------------
    def __enter__(self) -> TwoHosts:
        """Create the namespaces and the link."""
        self.create()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Remove everything that was made."""
        self.remove()

    def create(self) -> None:
        """Make both namespaces, the link, the addresses and the multicast routes (discovery).

        Raises:
            NetnsError: A command failed (everything made so far is removed).
        """
        try:
            for ns in (self.hardware_ns, self.controller_ns):
                _run(['ip', 'netns', 'add', ns])
                self._made.append(ns)
                _run(['ip', '-n', ns, 'link', 'set', 'lo', 'up'])
            if self.kind == 'veth':
                # made directly inside the namespaces: the names never meet the host's interfaces
                _run(['ip', 'link', 'add', self.hardware_if, 'netns', self.hardware_ns, 'type', 'veth',
                      'peer', 'name', self.controller_if, 'netns', self.controller_ns])
            else:
                for ns, name in self._ends():
                    _run([*self.exec_prefix(ns), 'ip', 'tuntap', 'add', 'dev', name, 'mode', 'tap'])
                self._start_relay()
            for (ns, name), host in zip(self._ends(), (HARDWARE_HOST, CONTROLLER_HOST), strict=True):
                _run(['ip', '-n', ns, 'addr', 'add', f'{SUBNET}.{host}/24', 'dev', name])
            self.heal()
        except BaseException:
            self.remove()
            raise

    def remove(self) -> None:
        """Stop the relay and delete both namespaces (their interfaces and rules go with them)."""
        if self._relay is not None:
            if self._relay.poll() is None:
                self._relay.terminate()
                try:
                    self._relay.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    self._relay.kill()
                    self._relay.wait()
            for pipe in (self._relay.stdin, self._relay.stdout):
                if pipe is not None:
                    pipe.close()
            self._relay = None
        if self._relay_out is not None:
            self._relay_out.close()
            self._relay_out = None
        if self.kind == 'relay' and self._made:
            for ns, name in self._ends():   # TAP devices are deleted with their namespace too; be sure
                _run(['ip', '-n', ns, 'link', 'del', name], check=False)
        while self._made:
            _run(['ip', 'netns', 'del', self._made.pop()], check=False)

    def _ends(self) -> list[tuple[str, str]]:
        return [(self.hardware_ns, self.hardware_if), (self.controller_ns, self.controller_if)]

    def _start_relay(self) -> None:
        cmd = [sys.executable, '-m', 'pantilt_tools.launch.tap_relay',
               '--delay-ms', repr(self.delay_s * 1e3), '--priority', str(self._relay_priority), '--control',
               f'{self.hardware_ns}:{self.hardware_if}', f'{self.controller_ns}:{self.controller_if}']
        stderr = open(self._relay_log, 'a') if self._relay_log is not None else None
        self._relay_out = stderr
        self._relay = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       stderr=stderr, text=True)
        line = self._relay.stdout.readline() if self._relay.stdout is not None else ''
        if not line.startswith('ready'):
            code = self._relay.poll()
            raise NetnsError(f'tap relay did not start (exit {code}): {line.strip()}')

    # -- the link's state -------------------------------------------------------------------------
    def cut(self) -> None:
        """Take both ends of the link down (as an unplugged cable: the carrier goes, routes with it)."""
        for ns, name in self._ends():
            _run(['ip', '-n', ns, 'link', 'set', name, 'down'])

    def heal(self) -> None:
        """Bring both ends up again and restore the multicast route that discovery uses."""
        for ns, name in self._ends():
            _run(['ip', '-n', ns, 'link', 'set', name, 'up'])
            _run(['ip', '-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', name])

    def set_loss(self, probability: float) -> None:
        """Drop packets entering the controller's namespace over the link at random (0 removes the rule).

        Args:
            probability: Per-packet drop probability, 0..1 (``iptables -m statistic --mode random``, or
                per frame in the relay).

        Raises:
            NetnsError: Out of range, or iptables failed (not installed, say).
        """
        if not 0.0 <= probability <= 1.0:
            raise NetnsError(f'loss: a probability in 0..1 expected, got {probability!r}')
        if self.loss_via == 'relay':
            answer = self._ask_relay(f'loss {probability!r}')
            if not answer.startswith('loss '):
                raise NetnsError(f'tap relay refused the loss {probability!r}: {answer}')
            self._loss = probability
            return
        ipt = [*self.exec_prefix(self.controller_ns), 'iptables']
        self._dropped += self._rule_drops()
        _run([*ipt, '-F', 'INPUT'])
        if probability > 0.0:
            _run([*ipt, '-A', 'INPUT', '-i', self.controller_if, '-m', 'statistic', '--mode', 'random',
                  '--probability', f'{probability:.6f}', '-j', 'DROP'])
        self._loss = probability

    def dropped_packets(self) -> int:
        """Packets (frames, with the relay) the loss has dropped since the link was made."""
        if self.loss_via == 'relay':
            answer = self._ask_relay('count')
            return int(answer.split()[1]) if answer.startswith('lost ') else 0
        return self._dropped + self._rule_drops()

    def _ask_relay(self, command: str) -> str:
        """Send one control line to the relay; its one-line answer."""
        relay = self._relay
        if relay is None or relay.poll() is not None or relay.stdin is None or relay.stdout is None:
            raise NetnsError('tap relay is not running')
        relay.stdin.write(command + '\n')
        relay.stdin.flush()
        return relay.stdout.readline().strip()

    def _rule_drops(self) -> int:
        if shutil.which('iptables') is None:
            return 0
        result = _run([*self.exec_prefix(self.controller_ns), 'iptables', '-L', 'INPUT', '-v', '-n', '-x'],
                      check=False)
        total = 0
        for line in result.stdout.splitlines():
            fields = line.split()
            if len(fields) > 2 and fields[2] == 'DROP' and fields[0].isdigit():
                total += int(fields[0])
        return total

    def counters(self) -> dict[str, LinkCounters]:
        """The link's counters per end (``'hardware'``, ``'controller'``)."""
        out = {}
        for side, (ns, name) in zip(('hardware', 'controller'), self._ends(), strict=True):
            data = json.loads(_run(['ip', '-n', ns, '-j', '-s', 'link', 'show', 'dev', name]).stdout)[0]
            stats = data['stats64']
            out[side] = LinkCounters(stats['rx']['bytes'], stats['tx']['bytes'], stats['rx']['packets'],
                                     stats['tx']['packets'])
        return out
