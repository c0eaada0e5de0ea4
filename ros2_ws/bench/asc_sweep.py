"""Reproducible runs behind docs/asc.md: the ASC on the reference rig through the in-process harness.

Usage (in the sourced shell, from /work/main):

    python ros2_ws/bench/asc_sweep.py paper       # the paper's preset: divergence, saturation, rates
    python ros2_ws/bench/asc_sweep.py table       # shipped default, the paper's 13 cases, 10 frames/s
    python ros2_ws/bench/asc_sweep.py table --rate 100
    python ros2_ws/bench/asc_sweep.py ablation    # what each ingredient of the default buys
    python ros2_ws/bench/asc_sweep.py custom      # tones off the 0.1 Hz grid
    python ros2_ws/bench/asc_sweep.py gain        # true m / nominal m̂₀
    python ros2_ws/bench/asc_sweep.py relock      # occlusions during the on phase, re-lock times
    python ros2_ws/bench/asc_sweep.py render      # one case with rendered images and the real tracker
    python ros2_ws/bench/asc_sweep.py long        # 600 s on: drift without the σ-modification
    python ros2_ws/bench/asc_sweep.py broadband   # sea-state base motion, alone and with a 2° tone at 0.45 Hz
    python ros2_ws/bench/asc_sweep.py restart     # the disturbance node killed and restarted (fault suite)

Every run: 2° per tone, 30 s off then 90 s on, attenuation of the true pointing error (camera angle) over
the last 30 s of each phase, render=False (vision noise 6e-5 rad) unless stated, seed 0.
Each section stays within about two CPU-minutes.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from pantilt_control.asc import AdaptiveSlidingController, AscParameters, SlidingPath, preset
from pantilt_hw.plant import RigParameters
from pantilt_tools.experiment.harness import LoopConfig, simulate
from pantilt_tools.experiment.metrics import attenuation_db, window_rms
from pantilt_tools.faults.cases import RELOCK_DB
from pantilt_tools.faults.metrics import relock_time
from pantilt_tools.faults.session import ATTENUATION_WINDOW_S
from stewart_disturbance.waveforms import BaseMotion

PAPER_CASES = [
    ((0.3,), ()), ((0.5,), ()), ((0.6,), ()), ((0.3, 0.5), ()), ((0.4, 0.6), ()),
    ((), (0.3,)), ((), (0.5,)), ((), (0.6,)), ((), (0.3, 0.5)), ((), (0.4, 0.6)),
    ((0.3,), (0.3,)), ((0.5,), (0.5,)), ((0.6,), (0.6,)),
]
CUSTOM_CASES = [((0.17,), ()), ((0.23, 0.71), ()), ((0.93,), ()), ((0.12,), ()), ((1.0,), ()),
                ((0.37,), (0.81,)), ((), (0.23, 0.71))]


def motion(yaw: tuple[float, ...], pitch: tuple[float, ...]) -> BaseMotion:
    """2° per tone on yaw and pitch, 2 s ramp."""
    cfg: dict = {'ramp_s': 2.0}
    if yaw:
        cfg['yaw'] = [{'amplitude_deg': 2.0, 'frequency_hz': f} for f in yaw]
    if pitch:
        cfg['pitch'] = [{'amplitude_deg': 2.0, 'frequency_hz': f, 'phase_deg': 40.0} for f in pitch]
    return BaseMotion.from_config(cfg)


def run(params: AscParameters, yaw, pitch, *, rate: float = 10.0, rig: RigParameters | None = None,
        render: bool = False, occlusions=(), stop: bool = True, on_s: float = 90.0) -> dict:
    """One run; attenuation per axis (dB) over the last 30 s of each phase and a few diagnostics."""
    cfg = LoopConfig(rig=rig or RigParameters(), frame_rate_hz=rate, off_s=30.0, on_s=on_s, render=render,
                     occlusions=tuple(occlusions))
    ctl = AdaptiveSlidingController(params)
    start = time.process_time()
    trace = simulate(cfg, motion(yaw, pitch), ctl, stop_on_divergence=stop)
    cpu = time.process_time() - start
    end = cfg.duration_s
    on_window = (end - 30.0, end)
    if trace.diverged and stop:
        on_window = (max(30.0, trace.t[-1] - 30.0), trace.t[-1] + 1e-9)
    att = []
    for k in range(2):
        off = window_rms(trace.t, trace.camera_angle[:, k], 0.0, 30.0)
        on = window_rms(trace.t, trace.camera_angle[:, k], *on_window)
        att.append(attenuation_db(off, on))
    on_mask = trace.t >= 30.0
    return {
        'att': att, 'diverged': trace.diverged, 'diverged_after_s': (trace.diverged_at_s - 30.0)
        if trace.diverged_at_s is not None else None, 'sat': trace.saturated_fraction,
        'max_on_deg': np.degrees(np.max(np.abs(trace.camera_angle[on_mask]), axis=0)),
        'freqs': ctl.frequencies_hz, 'm_hat': ctl.m_hat.copy(), 'cpu_s': cpu, 'trace': trace,
    }


def label(yaw, pitch) -> str:
    """Case name."""
    parts = []
    if yaw:
        parts.append('yaw ' + '+'.join(f'{f:g}' for f in yaw))
    if pitch:
        parts.append('pitch ' + '+'.join(f'{f:g}' for f in pitch))
    return ', '.join(parts)


def line(name: str, r: dict) -> str:
    """One printed row."""
    div = f'  DIVERGED {r["diverged_after_s"]:.2f} s after on' if r['diverged'] else ''
    return (f'{name:32s} yaw {r["att"][0]:6.1f} dB  pitch {r["att"][1]:6.1f} dB  sat {r["sat"][0]:.3f}/'
            f'{r["sat"][1]:.3f}  f {np.round(r["freqs"], 4).tolist()}  ({r["cpu_s"]:.1f} s cpu){div}')


def section_paper() -> None:
    """The paper's parameters at 10 Hz with one-frame delay."""
    paper = preset('paper')
    print('# paper preset (phi 0.1, eta 10, lambda 0.1, n 15, 0.1 Hz, eq. 17/18 as written), 10 frames/s')
    for yaw, pitch in PAPER_CASES:
        print(line(label(yaw, pitch), run(paper, yaw, pitch)))
    print('# not stopped at divergence (0.35 rad), 20 s on: the bounded motion the D/A saturation allows')
    frozen = paper.replace(adapt_weights=False, adapt_mass=False)
    for name, p in (('paper', paper), ('paper, no adaptation', frozen)):
        r = run(p, (0.5,), (), stop=False, on_s=20.0)
        tr = r['trace']
        on = tr.t >= 40.0
        rms_deg = np.degrees(np.sqrt(np.mean(tr.camera_angle[on] ** 2, axis=0)))
        print(f'{name:32s} RMS last 10 s {rms_deg} deg, '
              f'max {r["max_on_deg"]} deg, sat {r["sat"]}')
    print('# linear sampled loop (eq. 9 in the boundary layer), spectral radius vs frame rate, 1-frame delay')
    for rate in (10, 20, 50, 100, 200, 500, 1000, 2000):
        radius = SlidingPath.build(paper, 1.0 / rate).spectral_radius
        print(f'  {rate:5d} frames/s: eta/phi*T = {paper.loop_gain / rate:6.2f}, radius {radius:.4f}')


def section_table(rate: float) -> None:
    """The shipped default on the paper's cases."""
    p = preset('default')
    print(f'# default preset, {rate:g} frames/s, 1-frame delay')
    worst = math.inf
    for yaw, pitch in PAPER_CASES:
        r = run(p, yaw, pitch, rate=rate)
        print(line(label(yaw, pitch), r))
        excited = [k for k, tones in enumerate((yaw, pitch)) if tones]
        worst = min(worst, *(r['att'][k] for k in excited))
    print(f'worst excited axis: {worst:.1f} dB')


def section_ablation() -> None:
    """What each ingredient of the default buys, on two cases."""
    d = preset('default')
    variants = [
        ('default', d),
        ('plain regressor (eq. 17)', d.replace(regressor='plain', q_inv=d.q_inv * d.loop_gain)),
        ('no D/A modulator', d.replace(dac_bits=0)),
        ('fixed 15-term basis', preset('fixed_basis')),
        ('fixed basis, no modulator', preset('fixed_basis', dac_bits=0)),
        ('no weights (sliding only)', d.replace(adapt_weights=False)),
        ('m_hat adapted (eq. 18)', d.replace(adapt_mass=True)),
        ('q_inv 0.5', d.replace(q_inv=0.5)),
    ]
    for yaw, pitch in (((0.5,), ()), ((0.3, 0.5), ())):
        print(f'# {label(yaw, pitch)}, 10 frames/s')
        for name, p in variants:
            print(line(name, run(p, yaw, pitch)))


def section_custom() -> None:
    """Tones that are not harmonics of 0.1 Hz."""
    for name, p in (('default', preset('default')), ('fixed_basis', preset('fixed_basis'))):
        print(f'# {name}, 10 frames/s')
        for yaw, pitch in CUSTOM_CASES:
            print(line(label(yaw, pitch), run(p, yaw, pitch)))
    print('# default, 100 frames/s')
    for yaw, pitch in CUSTOM_CASES[:3]:
        print(line(label(yaw, pitch), run(preset('default'), yaw, pitch, rate=100.0)))


def section_gain() -> None:
    """True m over the nominal m̂₀ (the D/A full scale in N·m kept, so its code size is what m̂₀ implies)."""
    p = preset('default')
    base = RigParameters()
    print('# true m = ratio * nominal; D/A torque full scale unchanged (accel_full_scale scaled with m)')
    for ratio in (0.2, 0.3, 0.5, 0.7, 1.5, 2.0, 2.5, 3.0):
        m = (base.m[0] * ratio, base.m[1] * ratio)
        rig = replace(base, m=m, accel_full_scale=base.accel_full_scale * ratio)
        for yaw, pitch in (((0.5,), ()), ((0.4, 0.6), ()), ((0.6,), (0.6,))):
            print(line(f'ratio {ratio:g}: {label(yaw, pitch)}', run(p, yaw, pitch, rig=rig)))
    print('# true m = ratio * nominal, rig accel full scale kept at 20 rad/s^2 (D/A code size differs '
          'from what the modulator assumes)')
    for ratio in (0.5, 2.0):
        rig = replace(base, m=(base.m[0] * ratio, base.m[1] * ratio))
        print(line(f'ratio {ratio:g}: yaw 0.5', run(p, (0.5,), (), rig=rig)))


def settle_time(trace, start_s: float, bound_deg: float, until_s: float = math.inf) -> float:
    """Time from ``start_s`` until |x| stays within ``bound_deg`` on both axes (up to ``until_s``), s."""
    mask = (trace.t >= start_s) & (trace.t < until_s)
    over = np.where(np.any(np.degrees(np.abs(trace.camera_angle[mask])) > bound_deg, axis=1))[0]
    return float(trace.t[mask][over[-1]] - start_s + 0.01) if over.size else 0.0


def section_relock() -> None:
    """Occlusions during the on phase: the joints held (or zero torque) while lost, then the re-lock."""
    variants = (('default (joints held while lost)', preset('default')),
                ('zero torque while lost (lost_hold_hz 0)', preset('default', lost_hold_hz=0.0)),
                ('no re-lock phase, zero torque while lost', preset('default', relock_timeout_s=0.0,
                                                                    lost_hold_hz=0.0)))
    for name, p in variants:
        print(f'# {name}: yaw 0.5 Hz, 10 frames/s; settle: from re-lock until |x| stays within the bound')
        cases = (((60.0, 61.0),), ((60.0, 62.0),), ((60.0, 65.0),), ((60.0, 75.0),),
                 ((50.0, 50.5), (70.0, 73.0), (85.0, 86.0)))
        for occ in cases:
            r = run(p, (0.5,), (), occlusions=occ)
            tr = r['trace']
            last = max(end for _, end in occ)
            lost = np.zeros(tr.t.size, dtype=bool)
            for a, b in occ:
                lost |= (tr.t >= a) & (tr.t < b)
            during = np.degrees(np.max(np.abs(tr.camera_angle[lost])))
            after = (tr.t >= last) & (tr.t < last + 5.0)
            peak = np.degrees(np.max(np.abs(tr.camera_angle[after])))
            settle = ', '.join(f'{b:g} deg {settle_time(tr, last, b):.1f} s' for b in (0.1, 0.03, 0.01))
            print(line(f'occluded {occ}', r) + f'  max |x| while lost {during:.2f} deg, 5 s after re-lock '
                  f'{peak:.2f} deg; settle {settle}')


def section_render() -> None:
    """Rendered 640x480 images through the centroid tracker (slower)."""
    for yaw, pitch in (((0.5,), ()), ((0.23, 0.71), ())):
        print(line(f'rendered: {label(yaw, pitch)}', run(preset('default'), yaw, pitch, render=True)))


def section_long() -> None:
    """Run ten minutes on and look for drift without the σ-modification."""
    for name, p in (('default', preset('default')), ('sigma_w 0.002', preset('default', sigma_w=0.002))):
        r = run(p, (0.3, 0.5), (), on_s=600.0)
        tr = r['trace']
        d_hat = tr.estimates['d_hat']
        early = (tr.frame_t >= 90.0) & (tr.frame_t < 120.0)
        late = tr.frame_t >= tr.frame_t[-1] - 30.0
        print(line(f'{name}, 600 s on, yaw 0.3+0.5', r)
              + f'  RMS d_hat 60-90 s after on {np.sqrt(np.mean(d_hat[early] ** 2, axis=0))}'
              + f', last 30 s {np.sqrt(np.mean(d_hat[late] ** 2, axis=0))} rad/s^2')


def section_broadband() -> None:
    """Broadband (sea-state) base motion: the tonal test against ŵ frozen (feedback alone), with a tone."""
    sea = {'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.3, 'gamma': 3.3, 'n_tones': 48,
           'f_min_hz': 0.15, 'f_max_hz': 0.8}
    tone = {'amplitude_deg': 2.0, 'frequency_hz': 0.45}
    cases = (('sea state', {'yaw': [sea], 'pitch': [sea]}),
             ('sea state + 2 deg 0.45 Hz on yaw', {'yaw': [sea, tone], 'pitch': [sea]}))
    variants = (('default', preset('default')), ('w frozen', preset('default', adapt_weights=False)),
                ('constant_q_ratio 0.3', preset('default', constant_q_ratio=0.3)))
    for case, cfg in cases:
        motion = BaseMotion.from_config({**cfg, 'ramp_s': 2.0, 'seed': 7})
        for name, p in variants:
            loop = LoopConfig(rig=RigParameters(), frame_rate_hz=10.0, off_s=30.0, on_s=90.0, render=False,
                              seed=7)
            ctl = AdaptiveSlidingController(p)
            trace = simulate(loop, motion, ctl)
            on = [window_rms(trace.t, trace.camera_angle[:, k], 90.0, 120.0) for k in range(2)]
            att = [attenuation_db(window_rms(trace.t, trace.camera_angle[:, k], 0.0, 30.0), on[k])
                   for k in range(2)]
            print(f'{case:34s} {name:22s} yaw {att[0]:6.2f} dB  pitch {att[1]:6.2f} dB  RMS on '
                  f'{math.degrees(on[0]):.4f} / {math.degrees(on[1]):.4f} deg  '
                  f'f {np.round(ctl.frequencies_hz, 4)}')


class RestartedMotion:
    """The fault suite's kill-disturbance in-process.

    ``motion`` until ``stop_s``, the base held there for ``hold_s`` (the hardware keeps the last angle, at
    rest), then a new ``motion`` from its own time 0 (phase and ramp-in restarted), as a restarted
    disturbance node sends it.
    """

    def __init__(self, motion: BaseMotion, stop_s: float, hold_s: float) -> None:
        self.motion, self.stop_s, self.back_s = motion, stop_s, stop_s + hold_s

    def sample(self, t):
        """The :meth:`BaseMotion.sample` of the sequence."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        before = self.motion.sample(np.minimum(t, self.stop_s))
        after = self.motion.sample(np.maximum(t - self.back_s, 0.0))
        early, held = t < self.stop_s, (t >= self.stop_s) & (t < self.back_s)
        value = np.where(early | held, before.value, after.value)
        rate = np.where(early, before.rate, np.where(held, 0.0, after.rate))
        accel = np.where(early, before.accel, np.where(held, 0.0, after.accel))
        return type(before)(value, rate, accel)


def suite_relock_s(trace, since_s: float, off_rms: np.ndarray) -> float:
    """The fault suite's re-lock figure: from ``since_s`` to the first 4-s window at 30 dB, worst axis, s."""
    times = [relock_time(trace.t, trace.camera_angle[:, k], off_rms[k], since_s, float(trace.t[-1]),
                         RELOCK_DB, ATTENUATION_WINDOW_S) for k in range(2)]
    return math.nan if None in times else max(times)


def section_restart() -> None:
    """Both axes 0.5 Hz; at 80 s the base is held 3 s, then the disturbance starts again from phase 0."""
    motion = BaseMotion.from_config({'ramp_s': 2.0, 'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': 0.5}],
                                     'pitch': [{'amplitude_deg': 2.0, 'frequency_hz': 0.5}]})
    variants = (('default', preset('default')),
                ('no change detection', preset('default', freq_change_ratio=0.0)))
    for name, p in variants:
        cfg = LoopConfig(off_s=30.0, on_s=110.0, render=False, seed=1)
        trace = simulate(cfg, RestartedMotion(motion, 80.0, 3.0), AdaptiveSlidingController(p))
        off = np.sqrt(np.mean(trace.camera_angle[(trace.t >= 10.0) & (trace.t < 30.0)] ** 2, axis=0))
        print(f'{name:22s} 30 dB (4-s window) {suite_relock_s(trace, 83.0, off):.1f} s after the restart; '
              f'{suite_relock_s(trace, 30.0, off):.1f} s after switch-on')


def main() -> None:
    """Run one section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sections = ['paper', 'table', 'ablation', 'custom', 'gain', 'relock', 'render', 'long', 'broadband',
                'restart']
    parser.add_argument('section', choices=sections)
    parser.add_argument('--rate', type=float, default=10.0, help='frame rate for "table", frames/s')
    args = parser.parse_args()
    if args.section == 'table':
        section_table(args.rate)
    else:
        globals()[f'section_{args.section}']()


if __name__ == '__main__':
    main()
