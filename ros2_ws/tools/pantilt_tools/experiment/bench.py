"""``pantilt bench``: the costs of every stage and of the whole, written as JSON and Markdown.

Measured here (perf_counter, this machine, whatever else it is doing):

- tracker: ``CentroidTracker.process`` per 640×480 frame rendered by ``TargetScene`` (the detailed
  tracker benchmark, node over DDS included, is ``ros2_ws/bench/bench_tracker.py``);
- controller: ``update`` (per vision sample) and ``inner_command`` (per joint-state sample) of the ASC and
  the AVC, timed inside an in-process run of the paper's two-axis 0.6 Hz case;
- simulator: a plant step of one joint-state period and a 640×480 render;
- the in-process table (26 runs of 120 s, two workers);
- the graph in lock-step: real-time factor of a 120 s scenario;
- live graph (wall clock, 640×480): latency from the image's publication to the effort command that
  answers it, and the memory (RSS) of each node.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

RESULTS_DIR = Path(__file__).resolve().parents[3] / 'bench' / 'results'


def _stats_us(samples: list[float]) -> dict[str, float]:
    """Median, p99 and mean of durations given in seconds, in µs."""
    arr = np.asarray(samples, dtype=float) * 1e6
    if arr.size == 0:
        return {'n': 0}
    return {
        'n': int(arr.size),
        'median_us': round(float(np.median(arr)), 2),
        'p99_us': round(float(np.percentile(arr, 99)), 2),
        'mean_us': round(float(np.mean(arr)), 2),
    }


def bench_tracker(frames: int = 300) -> dict[str, Any]:
    """CentroidTracker.process per 640×480 frame (rendered disc, default noise, moving attitude)."""
    from pantilt_hw.scene import CameraParameters, TargetScene
    from pantilt_vision.centroid import CentroidTracker, TrackerParameters

    scene = TargetScene(CameraParameters(), seed=1)
    fx, _, cx, _, fy, cy, *_ = scene.camera_info_k()
    tracker = CentroidTracker(TrackerParameters())
    times, renders = [], []
    for i in range(frames):
        angle = 0.03 * np.array([math.sin(0.1 * i), math.cos(0.13 * i)])
        t0 = time.perf_counter()
        image = scene.render(angle)
        t1 = time.perf_counter()
        tracker.process(image, fx, fy, cx, cy)
        t2 = time.perf_counter()
        renders.append(t1 - t0)
        times.append(t2 - t1)
    return {'tracker_process': _stats_us(times), 'scene_render_640x480': _stats_us(renders)}


class _Timed:
    """An AxisController proxy that times ``update``, ``after_update`` and ``inner_command``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.update_s: list[float] = []
        self.after_s: list[float] = []
        self.inner_s: list[float] = []
        if hasattr(inner, 'after_update'):
            self.after_update = self._after_update

    @property
    def estimates(self) -> dict[str, np.ndarray]:
        return self.inner.estimates

    def reset(self) -> None:
        self.inner.reset()

    def update(self, *args: Any) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.inner.update(*args)
        self.update_s.append(time.perf_counter() - t0)
        return out

    def _after_update(self) -> None:
        t0 = time.perf_counter()
        self.inner.after_update()
        self.after_s.append(time.perf_counter() - t0)

    def inner_command(self, *args: Any) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.inner.inner_command(*args)
        self.inner_s.append(time.perf_counter() - t0)
        return out


def bench_controllers() -> dict[str, Any]:
    """Time ``update`` and ``inner_command`` of the ASC and the AVC inside an in-process run (render off)."""
    from dataclasses import replace

    from pantilt_tools.experiment.cases import case_scenario, paper_cases
    from pantilt_tools.experiment.controllers import make_controller
    from pantilt_tools.experiment.harness import simulate
    from pantilt_tools.experiment.runner import loop_config

    case = next(c for c in paper_cases() if c.slug == 'both-0.6')
    out: dict[str, Any] = {}
    for controller in ('asc', 'avc'):
        scenario = case_scenario(case, controller)
        scenario = replace(scenario, camera=replace(scenario.camera, render=False))
        timed = _Timed(make_controller(scenario))
        simulate(loop_config(scenario), scenario.disturbance.base_motion(), timed)
        out[controller] = {'update': _stats_us(timed.update_s), 'inner_command': _stats_us(timed.inner_s)}
        if timed.after_s:
            out[controller]['after_update'] = _stats_us(timed.after_s)
    return out


def bench_plant(steps: int = 5000) -> dict[str, Any]:
    """PanTiltPlant: set_torque_command + advance(10 ms) + measure_joints."""
    from pantilt_hw.plant import PanTiltPlant, RigParameters

    plant = PanTiltPlant(RigParameters(), seed=1)
    times = []
    for i in range(steps):
        t0 = time.perf_counter()
        plant.set_torque_command((1e-4 * math.sin(i * 0.01), 0.0))
        plant.advance(0.01)
        plant.measure_joints()
        times.append(time.perf_counter() - t0)
    return {'plant_step_10ms': _stats_us(times)}


def bench_table(quick: bool) -> dict[str, Any]:
    """Wall time of the in-process table (26 runs of 120 s, 2 workers)."""
    import io
    import tempfile

    from pantilt_tools.experiment.tables import run_tables, table_jobs

    jobs = table_jobs()
    if quick:
        jobs = jobs[:2]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        results, _ = run_tables(tmp, jobs=jobs, workers=2, stream=io.StringIO())
        wall = time.perf_counter() - t0
    run_walls = [r.result.get('wall_time_s', math.nan) for r in results if not r.error]
    return {
        'runs': len(jobs),
        'wall_s': round(wall, 2),
        'run_wall_median_s': round(statistics.median(run_walls), 3) if run_walls else None,
        'failed': sum(1 for r in results if r.error),
    }


def bench_graph_lockstep(quick: bool, compose: bool = False, thread_priority: int | None = None
                         ) -> dict[str, Any]:
    """Real-time factor of the graph in lock-step on the paper's two-axis 0.6 Hz case (ASC).

    ``compose``: the tracker and the controller in one process (the vision/control container);
    ``thread_priority``: SCHED_FIFO priority of the node processes (None: ``GRAPH_THREAD_PRIORITY``; the
    disturbance node 10 below).
    """
    from dataclasses import replace

    from pantilt_tools.experiment.cases import case_scenario, paper_cases
    from pantilt_tools.experiment.graph import GRAPH_THREAD_PRIORITY, run_graph
    from pantilt_tools.experiment.scenario import Phases

    case = next(c for c in paper_cases() if c.slug == 'both-0.6')
    scenario = case_scenario(case, 'asc')
    if quick:
        scenario = replace(scenario, phases=Phases(5.0, 10.0, 5.0))
    if thread_priority is None:
        thread_priority = GRAPH_THREAD_PRIORITY
    result = run_graph(scenario, compose=compose, thread_priority=thread_priority)
    sim = result.score.end_s
    return {
        'scenario': scenario.name,
        'composed': compose,
        'thread_priority': thread_priority,
        'sim_s': round(sim, 2),
        'wall_s': round(result.wall_time_s, 2),
        'real_time_factor': round(sim / result.wall_time_s, 2),
        'startup_s': float(result.diagnostics['runner']['startup_s']),
        'loop_real_time_factor': float(result.diagnostics['runner']['loop_real_time_factor']),
        'attenuation_db': {k: round(v.attenuation_db, 2) for k, v in result.score.axes.items()},
    }


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return math.nan


#: Frames at the start of the live latency run that are not counted (1 s at 10 Hz).
WARMUP_FRAMES = 10


def bench_live(seconds: float, compose: bool = False, round_trip: bool = False,
               thread_priority: int | None = None) -> dict[str, Any]:
    """Live graph on the wall clock: image publication → effort command latency, and the nodes' RSS.

    ``compose``: the tracker and the controller in one process (the vision/control container).
    ``thread_priority``: SCHED_FIFO priority of the node processes (None: ``GRAPH_THREAD_PRIORITY``; 0:
    the default scheduler); the disturbance node's is ``rig_priority`` of it (``graph_nodes``).

    ``latency_ms`` is the bar's figure: per image, from the hardware node's call to publish it to the
    return of the controller's publish of the effort command that answers it, both read on the host's
    monotonic clock by the nodes themselves (``pantilt_runtime.trace``, on for this run only), with the
    stages between them in ``stages_ms``. Only images published after control is enabled count, and of
    them the first ``WARMUP_FRAMES`` are left out (the first one took 60 ms: the law's first calls import
    and allocate).

    ``round_trip``: also take the images here (as raw bytes) and report ``round_trip_ms``, from an image's
    arrival here to the arrival here of the controller's ``/control/processed`` ack for its stamp: the
    figure earlier builds were measured by (it adds the ack's hop back and takes off part of the image's
    hop). Off by default: it costs the two cores a third copy of every image, and with the nodes under
    SCHED_FIFO this process, on the default scheduler, receives the image late, so the figure no longer
    bounds anything (``docs/latency.md``).
    """
    import io
    import tempfile
    from dataclasses import replace

    import rclpy
    from pantilt_runtime.allocator import keep_large_buffers
    from pantilt_runtime.executor import LowLatencyExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Image
    from std_msgs.msg import Float64MultiArray, Header
    from std_srvs.srv import SetBool

    from pantilt_runtime import cdr, trace
    from pantilt_tools.experiment.cases import case_scenario, paper_cases
    from pantilt_tools.experiment.graph import GRAPH_THREAD_PRIORITY, graph_nodes
    from pantilt_tools.launch import Launch, free_domain_id

    case = next(c for c in paper_cases() if c.slug == 'both-0.6')
    scenario = case_scenario(case, 'asc')
    with tempfile.TemporaryDirectory() as tmp:
        trace_dir = Path(tmp) / 'trace'
        live = [replace(n, env={**(n.env or {}), trace.ENV: str(trace_dir)})
                for n in graph_nodes(scenario, Path(tmp), str(Path(tmp) / 'nodes.log'), live=True,
                                     compose=compose, thread_priority=thread_priority)]
        domain = free_domain_id()
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        image_rx: dict[int, float] = {}
        latencies: list[float] = []
        commands = [0]
        enabled_at = [math.inf]   # perf_counter s
        enabled_ns = [0]          # monotonic ns, the nodes' trace clock
        try:
            with Launch(live, domain_id=domain, handle_signals=False, stdout=io.StringIO()) as launch:
                node = rclpy.create_node('bench_latency', context=context)

                def on_image(data: bytes) -> None:
                    arrived = time.perf_counter()
                    if arrived < enabled_at[0]:
                        return
                    sec, nanosec = cdr.read_stamp(data)
                    image_rx[sec * 10**9 + nanosec] = arrived

                def on_ack(msg: Header) -> None:
                    key = msg.stamp.sec * 10**9 + msg.stamp.nanosec
                    if msg.frame_id in ('image', '') and key in image_rx:
                        latencies.append(time.perf_counter() - image_rx.pop(key))

                def on_command(msg: Float64MultiArray) -> None:
                    commands[0] += 1

                if round_trip:
                    node.create_subscription(Image, '/camera/image_raw', on_image, qos_profile_sensor_data,
                                             raw=True)
                node.create_subscription(
                    Header,
                    '/control/processed',
                    on_ack,
                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                )
                node.create_subscription(Float64MultiArray, '/pantilt/effort_command', on_command, 10)
                keep_large_buffers()
                executor = LowLatencyExecutor(context=context)
                executor.add_node(node)
                from pantilt_tools.experiment.graph import _start_hardware

                _start_hardware(node, executor)
                enable = node.create_client(SetBool, '/controller/enable')
                if enable.wait_for_service(timeout_sec=20.0):
                    future = enable.call_async(SetBool.Request(data=True))
                    executor.spin_until_future_complete(future, timeout_sec=10.0)
                enabled_at[0], enabled_ns[0] = time.perf_counter(), time.monotonic_ns()
                end = time.monotonic() + seconds
                rss: dict[str, float] = {}
                while time.monotonic() < end and launch.wait(0) is None:
                    executor.spin_once(timeout_sec=0.05)
                for label, proc in launch.processes().items():
                    rss[label] = _rss_mb(proc.pid)
                rss['experiment runner (this process)'] = _rss_mb(os.getpid())
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        # the nodes have stopped (the launch is left), so their traces are written
        traces = trace.read_traces(trace_dir)
        traced = trace_stages(traces, enabled_ns[0], WARMUP_FRAMES)
        # which node's marks a run lacks, when it counts no frame (a trace file not written)
        trace_files = sorted(p.stem.rsplit('-', 1)[0] for p in trace_dir.glob('*.csv'))
        marks = {event: len(traces.get(event, {})) for event in TRACE_PATH}
    round_trip = _median_p99(np.asarray(latencies[WARMUP_FRAMES:]) * 1e3)
    return {
        'seconds': seconds,
        'composed': compose,
        'thread_priority': GRAPH_THREAD_PRIORITY if thread_priority is None else thread_priority,
        'frames': traced['frames'],
        'trace_files': trace_files,
        'trace_marks': marks,
        'acks_matched': round_trip['n'],
        'warmup_frames_left_out': WARMUP_FRAMES,
        'effort_commands': commands[0],
        'latency_ms': traced['latency_ms'],
        'stages_ms': traced['stages_ms'],
        'round_trip_ms': round_trip,
        'rss_mb': rss,
    }


#: The trace events on the image → command path, in order (``pantilt_runtime.trace`` marks).
TRACE_PATH = ('image_publish', 'image_received', 'angles_published', 'angles_received', 'command_published')
#: What each step between two consecutive events is.
TRACE_STAGES = {
    'image_received': 'image hop (publish call → tracker callback)',
    'angles_published': 'tracker (centroid, found and angles published)',
    'angles_received': 'angles hop (→ controller callback)',
    'command_published': 'controller (law update, command published)',
}


def _median_p99(values_ms: np.ndarray) -> dict[str, Any]:
    if not values_ms.size:
        return {'median': None, 'p99': None, 'n': 0}
    return {'median': round(float(np.median(values_ms)), 3),
            'p99': round(float(np.percentile(values_ms, 99)), 3), 'n': int(values_ms.size)}


def trace_stages(traces: dict[str, dict[int, int]], after_ns: int, warmup: int) -> dict[str, Any]:
    """Image publication → command publication per image from the nodes' trace marks (ns).

    Args:
        traces: ``{event: {image stamp ns: monotonic ns}}`` (``pantilt_runtime.trace.read_traces``).
        after_ns: only images whose publication started after this monotonic time (ns) count.
        warmup: of those, the first ``warmup`` (in publication order) are left out.

    Returns:
        ``frames`` (images counted: every event of the path marked), ``latency_ms`` (median, p99, n of
        ``command_published − image_publish``) and ``stages_ms`` (the same per step of ``TRACE_PATH``).
    """
    published = traces.get(TRACE_PATH[0], {})
    keys = sorted((t, k) for k, t in published.items() if t > after_ns)
    keys = [k for _, k in keys][warmup:]
    complete = [k for k in keys if all(k in traces.get(e, {}) for e in TRACE_PATH)]
    times = np.array([[traces[e][k] for e in TRACE_PATH] for k in complete], dtype=np.int64).reshape(
        len(complete), len(TRACE_PATH))
    total = (times[:, -1] - times[:, 0]) * 1e-6
    stages = {TRACE_STAGES[e]: _median_p99((times[:, i + 1] - times[:, i]) * 1e-6)
              for i, e in enumerate(TRACE_PATH[1:])}
    return {'frames': len(complete), 'latency_ms': _median_p99(total), 'stages_ms': stages}


def _section(name: str, fn: Callable[[], dict[str, Any]], results: dict[str, Any]) -> None:
    print(f'bench: {name} …', file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        results[name] = fn()
    except Exception as exc:  # one failing stage does not lose the others
        results[name] = {'error': f'{type(exc).__name__}: {exc}'}
    print(f'bench: {name} done in {time.perf_counter() - t0:.1f} s', file=sys.stderr, flush=True)


def markdown(results: dict[str, Any]) -> str:
    """The results as a Markdown page."""
    m = results['machine']
    lines = [
        '# Benchmarks',
        '',
        f'{results["date"]} on {m["cpus"]} cores ({m["processor"]}), {m["system"]}, Python {m["python"]}; '
        'perf_counter, a shared machine (figures vary about 2× run to run). CPU reference: '
        f'`sum(range(50))` in {m.get("cpu_reference_ns", float("nan")):.0f} ns (lower is faster).',
        '',
        '| what | figure |',
        '|---|---|',
    ]

    def row(what: str, value: str) -> None:
        lines.append(f'| {what} | {value} |')

    def us(d: dict[str, Any]) -> str:
        return (
            f'median {d["median_us"]:.1f} µs, p99 {d["p99_us"]:.1f} µs (n = {d["n"]})'
            if 'median_us' in d
            else str(d)
        )

    t = results.get('tracker', {})
    if 'tracker_process' in t:
        row('tracker: `CentroidTracker.process`, 640×480 mono8', us(t['tracker_process']))
        row('simulator: `TargetScene.render`, 640×480', us(t['scene_render_640x480']))
    p = results.get('plant', {})
    if 'plant_step_10ms' in p:
        row('simulator: plant step (command + 10 ms advance + RVDT read)', us(p['plant_step_10ms']))
    c = results.get('controllers', {})
    for name in ('asc', 'avc'):
        if name in c:
            row(f'controller {name.upper()}: `update` (per vision sample)', us(c[name]['update']))
            if 'after_update' in c[name]:
                row(f'controller {name.upper()}: `after_update` (deferred, after the command is out)',
                    us(c[name]['after_update']))
            row(
                f'controller {name.upper()}: `inner_command` (per joint-state sample)',
                us(c[name]['inner_command']),
            )
    tb = results.get('table', {})
    if 'wall_s' in tb:
        row(f'in-process table ({tb["runs"]} runs of 120 s, 2 workers)', f'{tb["wall_s"]:.1f} s wall')
    for key, layout in (('graph_lockstep', 'separate processes'),
                        ('graph_lockstep_composed', 'tracker + controller in one process')):
        g = results.get(key, {})
        if 'real_time_factor' in g:
            row(
                f'graph in lock-step (paper both-0.6, ASC), {layout}{_priority(g)}',
                f'{g["sim_s"]:.0f} s simulated in {g["wall_s"]:.1f} s wall: '
                f'real-time factor {g["real_time_factor"]:.2f} (start-up {g["startup_s"]:.1f} s; '
                f'after it {g["loop_real_time_factor"]:.2f})',
            )
    for key, layout in (('live', 'separate processes'),
                        ('live_composed', 'tracker + controller in one process, angles handed over in it')):
        live = results.get(key, {})
        if live.get('latency_ms', {}).get('median') is not None:
            lat = live['latency_ms']
            row(
                f'live graph: image publication → effort command publication, {layout}{_priority(live)}',
                f'median {lat["median"]:.2f} ms, p99 {lat["p99"]:.2f} ms ({lat["n"]} frames)',
            )
            for stage, d in live.get('stages_ms', {}).items():
                if d.get('median') is not None:
                    row(f'… of which {stage}', f'median {d["median"]:.2f} ms, p99 {d["p99"]:.2f} ms')
        rt = live.get('round_trip_ms', {})
        if rt.get('median') is not None:
            row(
                f'live graph: image arrival → ack arrival in the measuring process, {layout}',
                f'median {rt["median"]:.2f} ms, p99 {rt["p99"]:.2f} ms ({rt["n"]} frames)',
            )
        for label, mb in live.get('rss_mb', {}).items():
            row(f'memory (RSS), {layout}: {label}', f'{mb:.0f} MB')
    for name, value in results.items():
        if isinstance(value, dict) and 'error' in value:
            row(f'{name}: FAILED', value['error'].replace('|', '/').splitlines()[0])
    return '\n'.join(lines) + '\n'


def _priority(section: dict[str, Any]) -> str:
    value = section.get('thread_priority')
    if value is None:
        return ''
    return f', nodes under SCHED_FIFO {value}' if value else ', nodes on the default scheduler'


def cpu_reference_ns() -> float:
    """Best of 5 timings of ``sum(range(50))`` in this interpreter, ns (lower is faster).

    How fast this machine runs Python today, so that figures taken on different days can be compared: the
    same 2-core machine kind gave 716–1010 ns within one session (2026-12-17).
    """
    import timeit

    return round(min(timeit.repeat('sum(range(50))', number=100_000, repeat=5)) / 100_000 * 1e9, 1)


def run_bench(out_dir: str | Path | None = None, quick: bool = False) -> int:
    """Run every benchmark, write ``bench.json`` and ``bench.md``; returns the exit code."""
    out = Path(out_dir) if out_dir else RESULTS_DIR
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {
        'date': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime()),
        'machine': {
            'cpus': os.cpu_count(),
            'processor': platform.processor() or platform.machine(),
            'system': f'{platform.system()} {platform.release()}',
            'python': platform.python_version(),
            'cpu_reference_ns': cpu_reference_ns(),
        },
        'quick': quick,
    }
    _section('tracker', lambda: bench_tracker(60 if quick else 300), results)
    _section('plant', lambda: bench_plant(500 if quick else 5000), results)
    _section('controllers', bench_controllers, results)
    _section('table', lambda: bench_table(quick), results)
    _section('graph_lockstep', lambda: bench_graph_lockstep(quick), results)
    _section('graph_lockstep_composed', lambda: bench_graph_lockstep(quick, compose=True), results)
    _section('live', lambda: bench_live(5.0 if quick else 20.0), results)
    _section('live_composed', lambda: bench_live(5.0 if quick else 20.0, compose=True), results)
    (out / 'bench.json').write_text(json.dumps(results, indent=2) + '\n', encoding='utf-8')
    (out / 'bench.md').write_text(markdown(results), encoding='utf-8')
    print(markdown(results))
    print(f'written: {out / "bench.json"}, {out / "bench.md"}')
    return 1 if any(isinstance(v, dict) and 'error' in v for v in results.values()) else 0
