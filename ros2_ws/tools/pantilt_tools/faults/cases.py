"""The fault cases: each injects one fault into the live loop and measures its effect (``pantilt faults``).

Every case gets the running :class:`~pantilt_tools.faults.session.LoopSession` (the loop on the wall clock,
control on) and returns a :class:`~pantilt_tools.faults.result.CaseResult`; ``relock`` asks it to wait for
the loop to be locked again (≥ ``RELOCK_DB`` over a window) and to time that, which the short versions in
the test suite leave out. A node that dies without being killed by the case is a crash.

- ``kill-tracker``: SIGKILL the tracker: the controller's safe output (zero torque, ASC) within
  ``input_timeout_s`` of the last target angles (+ one joint-state period, when it is checked).
- ``kill-controller``: SIGKILL the controller: the hardware's watchdog sets the torque to zero within
  ``command_timeout_s`` + one integration step of the last command; a restarted controller re-locks.
- ``kill-hardware``, ``kill-disturbance``: the others stay up and report the loss on ``/diagnostics``.
- ``malformed-<topic>``: malformed messages on every topic a node reads: each counted, no node dies.
- ``disk-full``: the recorder (``ros2 bag record``) on a file-size limit and on a full filesystem.
- ``respawn``: ``sim_closed_loop.py --respawn``: killed tracker / controller come back, the loop re-locks,
  a killed launcher leaves no process (its own graph).
- ``time-jump``: the simulator restarted under the nodes on sim time (its own graph).
"""

from __future__ import annotations

import math
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from pantilt_tools.faults import inputs
from pantilt_tools.faults.graph import NODE_NAMES, GraphSettings
from pantilt_tools.faults.result import CaseResult
from pantilt_tools.faults.session import SHAKEN_FRACTION, LoopSession

__all__ = ['CASES', 'RELOCK_DB', 'RELOCK_LIMIT_S', 'run_cases']

#: The re-lock target of issue 15: this attenuation over a window, within ``RELOCK_LIMIT_S``.
RELOCK_DB = 30.0
RELOCK_LIMIT_S = 30.0
#: How long a case waits beyond the limit before it calls the re-lock missed (to report the actual time), s.
RELOCK_WAIT_S = 60.0
#: The loop's settings the cases check against (ros2_ws/config: hardware.yaml, controller.yaml).
COMMAND_TIMEOUT_S = 0.3
INTEGRATION_STEP_S = 0.001
INPUT_TIMEOUT_S = 0.5
JOINT_STATE_PERIOD_S = 0.01
#: Slack of a live timing measured here against a node's own: two DDS deliveries and the node's thread
#: waking on a loaded host (load ≈ 10 on 2 cores: 2-8 ms seen), s.
DELIVERY_SLACK_S = 0.010
#: Diagnostics come about once a second: how long a case waits for a status, s.
DIAGNOSTICS_WAIT_S = 5.0
ROOT = Path(__file__).resolve().parents[4]
SCRIPT = ROOT / 'ros2_ws' / 'launch' / 'sim_closed_loop.py'


def _others_alive(session: LoopSession, but: str) -> list[str]:
    return [n for n in NODE_NAMES if n != but and not session.graph.alive(n)]


def _crashes(session: LoopSession, result: CaseResult) -> None:
    result.crashes = [f'{n} ({why})' for n, why in session.graph.crashes()]


def _last_before(samples: list[tuple[Any, ...]], t: float) -> float | None:
    times = [s[0] for s in samples if s[0] <= t]
    return times[-1] if times else None


def _wait_running(session: LoopSession, timeout_s: float = 15.0) -> bool:
    probe = session.probe
    since = time.time()
    return bool(probe.wait_for(lambda: probe.status_since(
        'controller', since, lambda s: s.values.get('state') == 'running'), timeout_s))


def _state(session: LoopSession) -> str:
    """The controller's latest state on /diagnostics."""
    status = session.probe.status('controller')
    return 'no status' if status is None else f'state {status.values.get("state")}: {status.message}'


def _recover(session: LoopSession, result: CaseResult, since: float, relock: bool) -> None:
    """Time from ``since`` to the loop running (short) or re-locked (``relock``), into ``result``."""
    probe = session.probe
    if relock:
        took = session.wait_relock(since, RELOCK_DB, RELOCK_WAIT_S)
        result.recover_s = took
        result.details['best_window_db'] = round(session.best_db, 1)
        result.recover_note = (f'from the restart to the end of the first {session_window(session):g}-s '
                               f'window at ≥ {RELOCK_DB:g} dB; target ≤ {RELOCK_LIMIT_S:g} s'
                               + ('' if took is not None else f'; best window {session.best_db:.1f} dB'))
        result.check(took is not None and took <= RELOCK_LIMIT_S,
                     f'no re-lock ≥ {RELOCK_DB:g} dB within {RELOCK_LIMIT_S:g} s'
                     + (f' (took {took:.1f} s)' if took is not None else f' (none in {RELOCK_WAIT_S:g} s)'))
    else:
        t = probe.wait_for(lambda: next((c[0] for c in list(probe.commands)
                                         if c[0] > since and any(v != 0.0 for v in c[1])), None), 30.0)
        result.recover_s = (t - since) if t else None
        result.recover_note = 'from the restart to the first non-zero command of the law'
        result.check(t is not None, 'the loop did not run again within 30 s')


def session_window(session: LoopSession) -> float:
    """The attenuation window, s."""
    from pantilt_tools.faults.session import ATTENUATION_WINDOW_S

    return ATTENUATION_WINDOW_S


def _restart(session: LoopSession, name: str) -> float:
    """Start ``name`` again; the controller is switched on again (the session starts it disabled)."""
    from std_srvs.srv import SetBool

    t = session.graph.start_node(name)
    if name == 'controller':
        response = session.probe.call(SetBool, '/controller/enable', SetBool.Request(data=True), 30.0)
        if response is None or not response.success:
            raise RuntimeError(f'restarted controller: ~/enable unanswered or refused ({response})')
    return t


# -- node kills -------------------------------------------------------------------------------------------
def _adapted_state_kept(probe: Any, since: float) -> str:
    """What a restarted controller kept of the adapted state, as its /diagnostics ``warm_start`` says."""
    sample = probe.status_since('controller', since, lambda s: not s.values.get('warm_start', '')
                                .startswith('pending'))
    said = sample.values.get('warm_start', '') if sample is not None else ''
    if said.startswith('yes'):
        return f'nothing of the adapted state (warm_start: {said})'
    return 'the adapted state (the new controller starts from its reset state' + (
        f'; warm_start: {said})' if said else ')')


def kill_tracker(session: LoopSession, relock: bool = True) -> CaseResult:
    """SIGKILL the tracker; the controller's safe output; the tracker restarted."""
    probe = session.probe
    result = CaseResult('kill-tracker', 'SIGKILL to the tracker (restarted 2 s later)')
    result.check(_wait_running(session),
                 f'the controller was not running before the kill ({_state(session)})')
    t_kill = session.graph.kill('tracker')
    session.graph.wait_exit('tracker')
    t_safe = probe.wait_for(lambda: next((c[0] for c in list(probe.commands)
                                          if c[0] > t_kill and c[1] == (0.0, 0.0)), None), 5.0)
    t_last = _last_before(list(probe.angles), time.time())
    limit = INPUT_TIMEOUT_S + JOINT_STATE_PERIOD_S + DELIVERY_SLACK_S
    if t_safe is not None and t_last is not None:
        result.safe_s = t_safe - t_last
    else:
        result.safe_s = None
    result.safe_note = (f'last target angles → first zero-torque command; target ≤ input_timeout_s '
                        f'{INPUT_TIMEOUT_S:g} + one joint-state period')
    result.check(result.safe_s is not None and result.safe_s <= limit,
                 f'no safe output within {limit:.3f} s of the last angles')
    stale = probe.wait_for(lambda: probe.status_since('controller', t_kill,
                                                      lambda s: s.values.get('state') == 'vision_stale'),
                           DIAGNOSTICS_WAIT_S)
    result.check(stale is not None, 'the controller did not report vision_stale on /diagnostics')
    down = _others_alive(session, 'tracker')
    result.check(not down, f'{down} went down with the tracker')
    probe.collect(1.5)
    frames_before = probe.images
    t_restart = _restart(session, 'tracker')
    _recover(session, result, t_restart, relock)
    result.lost = (f'the frames of the outage ({t_restart - t_kill:.1f} s, '
                   f'{round((t_restart - t_kill) * 10)} at 10 Hz); the ASC estimates kept (frozen)')
    result.details['images_during_restart'] = probe.images - frames_before
    _crashes(session, result)
    return result


def kill_controller(session: LoopSession, relock: bool = True) -> CaseResult:
    """SIGKILL the controller; the hardware watchdog's zero torque; the controller restarted."""
    probe = session.probe
    graph = session.graph
    result = CaseResult('kill-controller', 'SIGKILL to the controller (restarted 2 s later)')
    result.check(_wait_running(session),
                 f'the controller was not running before the kill ({_state(session)})')
    t_kill = graph.kill('controller')
    graph.wait_exit('controller')
    limit = COMMAND_TIMEOUT_S + INTEGRATION_STEP_S
    trip = probe.wait_for(lambda: _trip_after(graph.log_text('hardware'), t_kill - 0.05), 5.0)
    t_last = _last_before(list(probe.commands), t_kill + 0.05)
    # the simulator's own times of the trip and of the last command, from its log line
    result.safe_s = (trip[1] - trip[2]) if trip else None
    result.details['wall_s'] = round(trip[0] - t_last, 4) if trip and t_last is not None else None
    result.safe_note = (f'last command → the hardware watchdog\'s zero torque, in the simulator\'s time (its '
                        f'log line); target ≤ command_timeout_s {COMMAND_TIMEOUT_S:g} + integration step '
                        f'{INTEGRATION_STEP_S:g}; on the wall clock here {result.details["wall_s"]} s')
    result.check(result.safe_s is not None and result.safe_s <= limit + 1e-6,
                 f'torque not zero within {limit:.3f} s of the last command')
    if t_last is not None:   # the applied torque (first-order actuator lag) on /pantilt/joint_states
        before = [max(abs(v) for v in e[2]) for e in list(probe.efforts)
                  if t_last - 2.0 < e[0] <= t_last and e[2]]
        peak = max(before, default=0.0)
        t_small = probe.wait_for(lambda: next((e[0] for e in list(probe.efforts) if e[0] > t_last and e[2]
                                               and max(abs(v) for v in e[2]) <= 0.01 * peak), None), 3.0)
        result.details['effort_below_1pct_s'] = round(t_small - t_last, 4) if t_small else None
    tripped = probe.wait_for(lambda: probe.status_since('hardware', t_kill,
                                                        lambda s: s.values.get('watchdog_tripped') == 'True'),
                             DIAGNOSTICS_WAIT_S)
    result.check(tripped is not None, 'the hardware did not report the watchdog trip on /diagnostics')
    down = _others_alive(session, 'controller')
    result.check(not down, f'{down} went down with the controller')
    probe.collect(1.5)
    t_restart = _restart(session, 'controller')
    _recover(session, result, t_restart, relock)
    result.lost = f'{_adapted_state_kept(probe, t_restart)}; {t_restart - t_kill:.1f} s without control'
    _crashes(session, result)
    return result


def _kill_reported(session: LoopSession, name: str, reporters: dict[str, Callable[[Any], bool]],
                   relock: bool, what: str) -> CaseResult:
    probe = session.probe
    result = CaseResult(f'kill-{name}', f'SIGKILL to the {name} node (restarted 3 s later)')
    result.check(_wait_running(session),
                 f'the controller was not running before the kill ({_state(session)})')
    t_kill = session.graph.kill(name)
    session.graph.wait_exit(name)
    reported = {}
    for reporter, predicate in reporters.items():
        sample = probe.wait_for(lambda r=reporter, p=predicate: probe.status_since(r, t_kill, p),
                                DIAGNOSTICS_WAIT_S + 2.0)
        reported[reporter] = sample
        result.check(sample is not None, f'{reporter} did not report the loss on /diagnostics')
    times = [s.t - t_kill for s in reported.values() if s is not None]
    result.safe_s = max(times) if len(times) == len(reporters) else None
    result.safe_note = f'kill → the loss reported on /diagnostics ({what}); diagnostics at 1 Hz'
    result.details['reports'] = {r: f'{s.message}' for r, s in reported.items() if s is not None}
    probe.collect(2.0)
    down = _others_alive(session, name)
    result.check(not down, f'{down} went down with the {name}')
    t_restart = _restart(session, name)
    _recover(session, result, t_restart, relock)
    _crashes(session, result)
    return result


def kill_hardware(session: LoopSession, relock: bool = True) -> CaseResult:
    """SIGKILL the hardware node: tracker and controller stay up and report it."""
    result = _kill_reported(session, 'hardware', {
        'controller': lambda s: s.values.get('state') == 'joint_states_stale',
        'tracker': lambda s: s.message == 'no images'}, relock,
        'controller joint_states_stale, tracker no images')
    result.lost = ('the simulated rig\'s state (a new rig starts at rest); images and joint states of the '
                   'outage; the controller holds (zero torque) meanwhile')
    return result


def kill_disturbance(session: LoopSession, relock: bool = True) -> CaseResult:
    """SIGKILL the disturbance node: the hardware reports the base motion lost."""
    result = _kill_reported(session, 'disturbance', {
        'hardware': lambda s: 'base motion' in s.message}, relock, 'hardware: base motion lost')
    result.lost = 'the base motion (the base is held at its last angle); the tone\'s phase restarts'
    return result


#: Time between two malformed messages of a batch, s.
PAYLOAD_GAP_S = 0.05


# -- malformed input --------------------------------------------------------------------------------------
def malformed(session: LoopSession, relock: bool = False) -> list[CaseResult]:
    """Every malformed batch of :mod:`inputs` on its topic; each counted, no node dies."""
    results = []
    probe = session.probe
    for batch in inputs.batches():
        result = CaseResult(f'malformed {batch.topic}', batch.describe())
        if not probe.wait_matched(batch.topic, batch.msgtype, batch.readers, 10.0):
            result.failures.append(f'{batch.topic}: the readers did not match in 10 s')
            results.append(result)
            continue
        probe.collect(0.3)   # the matched reader's history is live
        start = {key: probe.counter(node, key) for node, key in batch.counters}
        t0 = time.time()
        for payload in batch.payloads(t0):
            probe.publish_raw(batch.topic, batch.msgtype, payload)
            # the readers keep the last 5 (sensor-data QoS) beside the loop's own messages (camera_info at
            # 10 Hz): 20 ms apart, a reader stalled 100 ms on a loaded machine lost 2 of 5 (CI, 2026-12-18)
            probe.collect(PAYLOAD_GAP_S)
        expected = batch.expected

        def counted(start: dict = start, batch: inputs.Batch = batch, expected: int = expected) -> bool:
            got = sum((probe.counter(n, k) or 0) - (start[k] or 0) for n, k in batch.counters)
            return got >= expected

        ok = probe.wait_for(counted, DIAGNOSTICS_WAIT_S)
        got = sum((probe.counter(n, k) or 0) - (start[k] or 0) for n, k in batch.counters)
        result.safe_s = (time.time() - t0) if ok else None
        result.safe_note = 'first message → every drop counted on /diagnostics'
        result.details['counted'] = got
        result.details['sent'] = len(batch.payloads(t0))
        result.check(got >= expected, f'{expected - got} of {expected} drops not counted '
                     f'({", ".join(k for _, k in batch.counters)})')
        result.lost = f'{expected} messages dropped and counted ({", ".join(k for _, k in batch.counters)})'
        down = [n for n in NODE_NAMES if not session.graph.alive(n)]
        result.check(not down, f'{down} died')
        running = _wait_running(session)
        result.recover_s = (time.time() - t0) if running else None
        result.recover_note = 'the controller running on /diagnostics again'
        result.check(running, f'the controller did not report running afterwards ({_state(session)})')
        _crashes(session, result)
        results.append(result)
    return results


# -- disk full --------------------------------------------------------------------------------------------
DISK_LIMIT_BYTES = 3 * 2**20
#: RLIMIT_FSIZE of the recorder: above Fast DDS's 16 MiB shared-memory segment (the project's profile),
#: which is a file too: under a smaller limit the recorder's participant has no shared memory, falls back to
#: UDP and loses the 300 KB images (best effort), so no image reached a 3 MiB limit in 60 s.
FSIZE_LIMIT_BYTES = 24 * 2**20
RECORD_TOPICS = ('/camera/image_raw', '/sim/ground_truth', '/pantilt/joint_states', '/pantilt/effort_command')


def _record_until_full(session: LoopSession, out: Path, preexec: Callable[[], None] | None) -> dict[str, Any]:
    env = dict(os.environ, **session.graph.env)
    ros2 = Path(sys.executable).with_name('ros2')
    t0 = time.time()
    proc = subprocess.Popen([str(ros2), 'bag', 'record', '-o', str(out), *RECORD_TOPICS], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
    try:
        stdout, stderr = proc.communicate(timeout=60.0)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20.0)
    return {'code': proc.returncode, 'stdout': stdout, 'stderr': stderr, 'took_s': time.time() - t0}


def _readable(out: Path, spare: Path) -> tuple[int, str]:
    """Messages readable of the bag ``out``, and how they were read.

    As it is, after a reindex, or (the filesystem full, where a reindex refuses) after copying it to
    ``spare`` and reindexing the copy.
    """
    import shutil

    from pantilt_tools.bags import BagError, check_openable, read_raw, reindex

    try:
        check_openable(out)
        return sum(1 for _ in read_raw(out)), 'as it is'
    except BagError:
        pass
    try:
        reindex(out)
        return sum(1 for _ in read_raw(out)), 'after ros2 bag reindex'
    except BagError as exc:
        if 'No space left' not in str(exc):
            raise
    copy = spare / out.name
    shutil.copytree(out, copy)
    reindex(copy)
    return sum(1 for _ in read_raw(copy)), ('after copying it off the full filesystem and ros2 bag reindex '
                                            '(a reindex in place refuses: no space, the original untouched)')


def disk_full(session: LoopSession, relock: bool = False,
              variants: tuple[str, ...] = ('fsize', 'tmpfs')) -> list[CaseResult]:
    """The recorder under a file-size limit (``fsize``), then on a full 3 MiB tmpfs (``tmpfs``).

    The tmpfs needs root: where ``mount`` is refused the variant is reported as skipped with the reason.
    """
    results = []
    with tempfile.TemporaryDirectory(prefix='pantilt-diskfull-') as tmp:
        limit = DISK_LIMIT_BYTES

        def fsize() -> None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (FSIZE_LIMIT_BYTES, FSIZE_LIMIT_BYTES))

        runs: list[tuple[str, Path, Callable[[], None] | None]] = []
        if 'fsize' in variants:
            runs.append(('disk-full (file-size limit)', Path(tmp) / 'fsize' / 'bag', fsize))
        mount = Path(tmp) / 'tmpfs'
        mount.mkdir()
        mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={limit}', 'tmpfs', str(mount)],
                                 capture_output=True, text=True) if 'tmpfs' in variants else None
        if mounted is not None and mounted.returncode == 0:
            runs.append(('disk-full (full tmpfs)', mount / 'bag', None))
        try:
            for name, out, preexec in runs:
                out.parent.mkdir(parents=True, exist_ok=True)
                size_mib = (FSIZE_LIMIT_BYTES if preexec else limit) // 2**20
                result = CaseResult(name, f'ros2 bag record of {len(RECORD_TOPICS)} topics (images included) '
                                    f'under {"RLIMIT_FSIZE" if preexec else "a tmpfs"} of {size_mib} MiB')
                run = _record_until_full(session, out, preexec)
                lines = [line for line in run['stderr'].splitlines() if line.strip()
                         and 'rcutils' not in line]
                errors = [line for line in lines if 'ERROR' in line or 'error' in line.lower()]
                result.safe_s = run['took_s']
                result.safe_note = 'start → the recorder stopped by itself with its error'
                result.details['exit_code'] = run['code']
                result.details['error'] = errors[0][-200:] if errors else ''
                result.check(run['code'] not in (0, None), f'exit code {run["code"]} (non-zero expected)')
                result.check(bool(errors), 'no error line from the recorder')
                result.check('Traceback' not in run['stderr'], 'a traceback instead of a clear error')
                try:
                    spare = Path(tmp) / f'spare-{len(results)}'
                    spare.mkdir()
                    count, how = _readable(out, spare)
                    size = sum(f.stat().st_size for f in out.rglob('*') if f.is_file())
                    result.lost = (f'what came after the limit; {count} messages readable {how} '
                                   f'({size / 2**20:.2f} MiB on disk)')
                    result.details['readable_messages'] = count
                    result.check(count > 0, 'nothing readable of what was written before')
                except Exception as exc:
                    result.failures.append(f'the bag is not readable: {type(exc).__name__}: {exc}')
                down = [n for n in NODE_NAMES if not session.graph.alive(n)]
                result.check(not down, f'{down} died')
                _crashes(session, result)
                results.append(result)
        finally:
            if mounted is not None and mounted.returncode == 0:
                subprocess.run(['umount', str(mount)], capture_output=True)
        if mounted is not None and mounted.returncode != 0:
            skipped = CaseResult('disk-full (full tmpfs)', 'skipped: mount -t tmpfs refused: '
                                 + (mounted.stderr.strip() or f'exit {mounted.returncode}'))
            results.append(skipped)
    return results


# -- respawn: the launch script's own supervision ---------------------------------------------------------
#: The hardware's watchdog line with its sim times (pantilt_hw.sim_loop).
_TRIP = re.compile(r'watchdog: no command for [\d.]+ s, torque set to zero \(sim time ([\d.]+) s, the last '
                   r'command at ([\d.]+) s\)')


def _trip_after(text: str, since: float) -> tuple[float, float, float] | None:
    """(log time, sim time of the trip, sim time of its last command) of the first trip after ``since``."""
    for line in text.splitlines():
        trip = _TRIP.search(line)
        logged = re.search(r'\[(\d+\.\d+)\]', line)
        if trip and logged and float(logged.group(1)) > since:
            return float(logged.group(1)), float(trip.group(1)), float(trip.group(2))
    return None


_STARTED = re.compile(r'\[launch\] (\w+): started \(pid (\d+)\)')


def _gone(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ('Z', 'X')


def respawn(directory: Path, relock: bool = True, progress: TextIO | None = None,
            off_rms: tuple[float, float] | None = None, thread_priority: int = 0) -> list[CaseResult]:
    """``sim_closed_loop.py --respawn``: tracker and controller killed in turn, then the launcher itself."""
    import threading

    from std_srvs.srv import SetBool

    from pantilt_tools.faults.probe import Probe
    from pantilt_tools.launch import free_domain_id

    domain = free_domain_id()
    lines: list[str] = []
    proc = subprocess.Popen([sys.executable, str(SCRIPT), '--domain-id', str(domain), '--respawn',
                             '--thread-priority', str(thread_priority), '--preset', 'yaw-0.5',
                             '--controller', 'asc',
                             '--sigint-timeout', '5'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    session = LoopSession(directory, GraphSettings(), domain_id=domain)   # its attenuation helpers only
    probe = session.probe = Probe(domain)
    results = []

    def pids() -> dict[str, int]:
        out: dict[str, int] = {}
        for line in list(lines):
            m = _STARTED.search(line)
            if m:
                out[m.group(1)] = int(m.group(2))
        return out

    try:
        up = probe.wait_for(lambda: len(probe.truth) > 50 and len(probe.commands) > 10
                            and len(pids()) >= 4, 60.0)
        if not up:
            r = CaseResult('respawn', 'sim_closed_loop.py --respawn')
            r.failures.append('the launch did not come up in 60 s:\n' + ''.join(lines[-10:]))
            return [r]
        if off_rms is None:   # the control-off baseline, as the session measures it
            probe.call(SetBool, '/controller/enable', SetBool.Request(data=False))
            t = time.time()
            probe.collect(8.0)
            from pantilt_tools.faults.metrics import rms
            off_rms = tuple(rms(session.errors(t, time.time(), a)[1]) for a in (0, 1))
            probe.call(SetBool, '/controller/enable', SetBool.Request(data=True))
        session.off_rms = off_rms
        biggest = max(off_rms)
        session.axes = tuple(a for a in (0, 1) if off_rms[a] >= SHAKEN_FRACTION * biggest)
        if relock:
            session.wait_relock(time.time(), RELOCK_DB, 90.0)
        for name in ('tracker', 'controller'):
            result = CaseResult(f'respawn {name}', f'sim_closed_loop.py --respawn: SIGKILL to the {name}')
            old = pids()[name]
            t_kill = time.time()
            os.kill(old, signal.SIGKILL)
            new = probe.wait_for(lambda n=name, o=old: pids().get(n) if pids().get(n) != o else None, 20.0)
            result.safe_s = (time.time() - t_kill) if new else None
            result.safe_note = 'kill → the new process started by the launcher (respawn delay 1 s)'
            result.check(new is not None, f'{name} not respawned within 20 s')
            result.check(proc.poll() is None, f'the launch ended: {"".join(lines[-3:])}')
            if new:
                t_restart = time.time()
                if relock:
                    took = session.wait_relock(t_restart, RELOCK_DB, RELOCK_WAIT_S)
                    result.recover_s = took
                    result.details['best_window_db'] = round(session.best_db, 1)
                    result.recover_note = (f'respawn → a window ≥ {RELOCK_DB:g} dB; target ≤ '
                                           f'{RELOCK_LIMIT_S:g} s'
                                           + ('' if took is not None else f'; best {session.best_db:.1f} dB'))
                    result.check(took is not None and took <= RELOCK_LIMIT_S,
                                 f'no re-lock ≥ {RELOCK_DB:g} dB within {RELOCK_LIMIT_S:g} s'
                                 + (f' (took {took:.1f} s)' if took else ''))
                else:
                    t = probe.wait_for(lambda t_restart=t_restart: next((c[0] for c in list(probe.commands)
                                                                         if c[0] > t_restart
                                                     and any(v != 0.0 for v in c[1])), None), 30.0)
                    result.recover_s = (t - t_restart) if t else None
                    result.recover_note = 'respawn → the first non-zero command of the law'
                    result.check(t is not None, 'the loop did not run again within 30 s')
            result.lost = (_adapted_state_kept(probe, t_kill) if name == 'controller'
                           else 'the frames of the outage; the ASC estimates kept (frozen)')
            results.append(result)
        result = CaseResult('respawn: launcher killed', 'SIGKILL to sim_closed_loop.py --respawn itself')
        children = pids()
        t_kill = time.time()
        proc.kill()
        proc.wait(timeout=10.0)
        deadline = time.time() + 15.0
        while time.time() < deadline and not all(_gone(p) for p in children.values()):
            probe.collect(0.1)
        left = [f'{n} (pid {p})' for n, p in children.items() if not _gone(p)]
        result.safe_s = (time.time() - t_kill) if not left else None
        result.safe_note = 'launcher SIGKILL → every node process gone (parent-death signal)'
        result.check(not left, f'processes left behind: {left}')
        result.lost = 'the whole loop (by design: the launcher\'s nodes go with it)'
        results.append(result)
        return results
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                proc.kill()
        reader.join(timeout=5.0)
        probe.close()
        session.probe = None
        session.graph._launch_log.close()


# -- time jumping back ------------------------------------------------------------------------------------
def time_jump(directory: Path, relock: bool = True, progress: TextIO | None = None,
              thread_priority: int = 0) -> list[CaseResult]:
    """The simulator restarted under the nodes on sim time: sim time jumps back to 0."""
    results = []
    settings = GraphSettings(sim_time=True, thread_priority=thread_priority)
    with LoopSession(directory, settings) as session:
        probe = session.probe
        if relock:
            session.wait_relock(session.control_on_t, RELOCK_DB, 90.0)
        result = CaseResult('time-jump', 'the hardware (simulator, /clock owner) killed and restarted: sim '
                            'time jumps back to 0; then random bytes on /clock')
        result.check(_wait_running(session), 'the controller was not running before the jump')
        before = {k: probe.counter('controller', k) or 0 for k in
                  ('out_of_order_angles', 'out_of_order_joint_states', 'time_resets')}
        held = next((c[1] for c in reversed(list(probe.commands))), None)
        last_stamp = probe.efforts[-1][1] if probe.efforts else 0.0
        session.graph.kill('hardware')
        session.graph.wait_exit('hardware')
        t_restart = session.graph.start_node('hardware')
        # the first joint state of the new simulator (its stamps restart at 0)
        t_js = probe.wait_for(lambda: next((e[0] for e in list(probe.efforts)
                                            if e[0] > t_restart and e[1] < last_stamp), None), 30.0)
        result.check(t_js is not None, 'the restarted simulator published no joint states')
        if t_js is not None:
            probe.collect(1.0)
            after_jump = [c for c in list(probe.commands) if c[0] > t_js]
            first = after_jump[0][1] if after_jump else None
            result.details['held_before'] = held
            result.details['first_command_after'] = first
            result.check(first is not None and (first == (0.0, 0.0) or first != held),
                         f'the command held before the jump {held} applied after it')
        reset = probe.wait_for(lambda: (probe.counter('controller', 'time_resets') or 0)
                               > before['time_resets'], DIAGNOSTICS_WAIT_S)
        result.check(bool(reset), 'the controller reported no reset (time_resets) on /diagnostics')
        probe.collect(2.0)
        after = {k: probe.counter('controller', k) or 0 for k in before}
        growth = {k: after[k] - before[k] for k in ('out_of_order_angles', 'out_of_order_joint_states')}
        # inputs of the new time that reach the controller before its own /clock has jumped are behind its
        # stamps and refused (rightly: each subscription matches the new simulator on its own); once its
        # clock has jumped, none may be (that would be stale time kept)
        since = probe.counter('controller', 'out_of_order_since_time_reset')
        result.details['out_of_order_growth'] = growth
        result.details['out_of_order_since_reset'] = since
        result.check(since == 0, f'inputs refused as out of order after the controller reset on the jump: '
                                 f'{since} (stale time kept; before its reset: {growth})')
        base = probe.wait_for(lambda: probe.status_since(
            'hardware', t_restart, lambda s: s.values.get('base_motion') == 'interpolated'),
            DIAGNOSTICS_WAIT_S + 3.0)
        result.check(base is not None, 'the base motion did not resume on the new sim time')
        result.safe_s = (t_js - t_restart) if t_js else None
        result.safe_note = 'restart → first joint state of the new sim time (the nodes reset on it)'
        _recover(session, result, t_restart, relock)
        # then malformed /clock: short random bytes, and a valid Clock of random time (time jumps both ways)
        from rosgraph_msgs.msg import Clock

        if probe.wait_matched('/clock', Clock, 3, 5.0):
            sent = sum(probe.publish_raw('/clock', Clock, p) for p in inputs.clock_payloads())
            result.details['clock_payloads_sent'] = sent
            probe.collect(3.0)
            result.check(_wait_running(session),
                         f'the loop did not run after the bad /clock ({_state(session)})')
        since = result.details.get('out_of_order_since_reset')
        refused = sum(result.details.get('out_of_order_growth', {}).values()) - (since or 0)
        result.lost = ('the rig\'s and the law\'s state (both start again at sim time 0); '
                       f'{refused} inputs of the new time refused as out of order before the controller\'s '
                       f'clock jumped, {since} after')
        down = [n for n in NODE_NAMES if not session.graph.alive(n)]
        result.check(not down, f'{down} died')
        _crashes(session, result)
        results.append(result)
    return results


# -- the suite --------------------------------------------------------------------------------------------
#: Cases that run against the shared live loop, in order; then those with a graph of their own.
SESSION_CASES: dict[str, Callable[..., Any]] = {
    'kill-tracker': kill_tracker, 'kill-controller': kill_controller, 'kill-hardware': kill_hardware,
    'kill-disturbance': kill_disturbance, 'malformed': malformed, 'disk-full': disk_full}
OWN_GRAPH_CASES: dict[str, Callable[..., Any]] = {'respawn': respawn, 'time-jump': time_jump}
CASES = {**SESSION_CASES, **OWN_GRAPH_CASES}


def run_cases(names: list[str], directory: str | Path, progress: TextIO | None = None,
              relock: bool = True, thread_priority: int = 0) -> list[CaseResult]:
    """Run the cases ``names`` (keys of ``CASES``): a result per case, several for malformed and disk-full."""
    directory = Path(directory)
    results: list[CaseResult] = []

    def say(text: str) -> None:
        if progress is not None:
            progress.write(text + '\n')
            progress.flush()

    def add(name: str, out: Any, session: LoopSession | None = None) -> None:
        for r in out if isinstance(out, list) else [out]:
            if session is not None:
                r.details['stamp_lag_s'] = round(session.stamp_lag(), 3)
            results.append(r)
            say(f'  {r.name}: {"pass" if r.passed else "FAIL " + "; ".join(r.failures)}')

    shared = [n for n in names if n in SESSION_CASES]
    off_rms = None
    if shared:
        say(f'live loop: starting (cases {", ".join(shared)})')
        with LoopSession(directory / 'loop', GraphSettings(thread_priority=thread_priority)) as session:
            off_rms = session.off_rms
            say(f'  up in {session.startup_s:.1f} s, control-off RMS '
                f'{", ".join(f"{math.degrees(r):.3f}" for r in session.off_rms)} deg')
            if relock:
                took = session.wait_relock(session.control_on_t, RELOCK_DB, 120.0)
                say(f'  first lock ≥ {RELOCK_DB:g} dB after {took if took is None else round(took, 1)} s')
            for name in shared:
                say(f'case {name}')
                add(name, SESSION_CASES[name](session, relock=relock), session)
    if 'respawn' in names:
        say('case respawn')
        add('respawn', respawn(directory / 'respawn', relock=relock, progress=progress, off_rms=off_rms,
                               thread_priority=thread_priority))
    if 'time-jump' in names:
        say('case time-jump')
        add('time-jump', time_jump(directory / 'time-jump', relock=relock, progress=progress,
                                   thread_priority=thread_priority))
    return results
