"""
Benchmark of the wall-clock loop at real-time hybrid simulation rates (not a test).

For each period T of wall time per sample (default 10, 5, 2 ms and 1/1024 s; 20 samples per
cycle per tau/T, fine steps 2), it measures first the run's two physical limits: the machine's
floor (a bare SCHED_FIFO thread sleeping to absolute deadlines at T: lateness p99, max, wake-
ups later than T) and the DDS round trip between two real-time processes, one message per T
(p50 and p99). Then a wall run of the loop with each release (``computer``, the default: the
computer sends tau after the sample; ``latched``: it sends at once and the plant applies at the
due instant), at tau = T where the round trip allows it (p99 + floor p99 + one fine step, the
age a sampled state may have, within T), else at the smallest whole tau/T that does; and prints
realised delay p50 / p99 / max (from the plant's applied instants), the loop's excess (p99 -
tau - the floor's p99), missed frames, stale samples, outputs applied late, recorded and
expected states, messages lost, and the plant's and the computer's CPU time over the run's wall
time (each process's own ``process_time``; 1.00 = one core). Last, the guard's compute per
verdict at 10 ms and at 2 ms, judging every sample and every fifth.

``--seconds S`` sets each run's length (default 10; issue 33 asks 60); ``--periods`` the
periods in ms; ``--repeats N`` runs each row N times.
"""

import argparse
import math
import os
import tempfile

from bench_loop import paced_round_trip
from bench_scale import sleep_lateness
from compensators import LoopConfig, RunConfig
from hybrid_common import topics as tp
from hybrid_tools.analysis import final_reports, guard_final, timing
from hybrid_tools.capacity import check_capacity
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np

FINE_STEPS = 2
#: beyond this tau/T (from the round trip) a period is reported as not held, without a run
MAX_TAU = 8


def floor(period, seconds=3.0):
    """Lateness of a bare real-time thread sleeping to absolute deadlines at ``period``."""
    late, rt = sleep_lateness(seconds, period)
    return {'p99': float(np.percentile(late, 99)), 'max': float(late.max()),
            'over_T': int(np.sum(late > period)), 'n': int(late.size), 'rt': rt}


def whole_tau(period, rtt_p99, floor_p99):
    """Return the smallest whole tau/T >= 1 the measured round trip allows, and its need."""
    need = rtt_p99 + floor_p99 + period / FINE_STEPS
    return max(1, math.ceil(need / period - 1e-9)), need


def wall_config(t_wall, seconds, release, guard='', every=1, spc=20, tau_over_t=1.0):
    """Return the benchmark's wall run at ``t_wall`` s per sample (the same delay per cycle)."""
    spc = spc * tau_over_t          # the same delay per cycle as tau = T at spc: stable
    scale = max(1.0, 1e-3 / t_wall)     # problem T at least 1 ms (M_alpha within its range)
    period = t_wall * scale
    ma = -(2 * math.pi / (spc * period)) ** 2
    loop = LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=period, tau_over_t=tau_over_t,
                      compensator='delay')
    return RunConfig(loop=loop, clock='wall', cycles=seconds / (spc * t_wall),
                     time_scale=scale, fine_steps=FINE_STEPS, release=release, guard=guard,
                     guard_every=every)


def loop_run(tmp, t_wall, seconds, release, guard='', every=1, spc=20, tau_over_t=1.0,
             tag='', **launch):
    """
    One wall run at ``t_wall`` s per sample, ``spc`` samples per cycle; timing, integrity.

    ``launch`` are :class:`~hybrid_tools.launch.LaunchOptions` fields.
    """
    run = wall_config(t_wall, seconds, release, guard, every, spc, tau_over_t)
    path = os.path.join(tmp, f'w{t_wall * 1e6:.0f}{release}{guard}{tag}.mcap')
    s = run_loop(run, path, verify=False, force=True, **launch)
    rec = read_recording(path)
    tm = timing(rec)
    plant, comp = final_reports(rec)
    d = tm['delay'] or {}
    T = run.loop.period                  # realised delays are in problem time
    out = {'outcome': s['outcome'], 'p50': d.get('p50', math.nan) / T,
           'p99': d.get('p99', math.nan) / T, 'max': d.get('max', math.nan) / T,
           'missed': tm.get('missed', 0), 'stale': tm.get('stale', 0),
           'late': (plant or {}).get('late_outputs'), 'outputs': rec.counts.get(tp.OUTPUT, 0),
           'states': rec.counts.get(tp.STATE, 0), 'expected': run.n_states,
           'lost': tm['lost'], 'recorded': sum(rec.counts.values()),
           'cpu_plant': (plant or {}).get('cpu_share', math.nan),
           'cpu_computer': (comp or {}).get('cpu_share', math.nan),
           'cpu_recorder': (s.get('recorder_cpu') or {}).get('cpu_share', math.nan)}
    if guard:
        g = guard_final(rec)
        out['guard'] = (g['compute_p50'] / t_wall, g['compute_p99'] / t_wall, g['reports'],
                        g.get('noted', 0))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--seconds', type=float, default=10.0)
    p.add_argument('--periods', type=float, nargs='+', default=[10, 5, 2, 1000 / 1024],
                   metavar='MS')
    p.add_argument('--repeats', type=int, default=1)
    p.add_argument('--no-guard', action='store_true', help='skip the guard rows')
    args = p.parse_args()
    print(f'wall runs of {args.seconds:g} s, 20 tau/T samples/cycle, fine steps {FINE_STEPS} '
          '(delays in T; cpu: process time / wall time, plant and computer)')
    head = (f'{"T ms":>7} {"rtt p50/p99 ms":>14} {"tau":>4} {"release":9} {"floor p99/max":>13} '
            f'{">T":>3} {"delay p50/p99/max":>18} {"excess":>6} {"missed":>6} {"stale":>5} '
            f'{"late":>6} {"states":>13} {"lost":>4} {"cpu p/c":>9}')
    print(head + '\n' + '-' * len(head))
    notes, caps, measured = [], [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for ms in args.periods:
            t_wall = ms / 1000.0
            f0 = floor(t_wall)
            rtt = paced_round_trip(t_wall)
            tau, need = whole_tau(t_wall, rtt['p99'], f0['p99'])
            if rtt['lost'] or tau > MAX_TAU:
                # the middleware alone cannot keep up one message per T: no loop can
                print(f'{ms:7.4g} {rtt["p50"] * 1e3:6.3f}/{rtt["p99"] * 1e3:6.3f}  not held: a '
                      f'round trip per T is beyond this machine (p99 {rtt["p99"] / t_wall:.0f} '
                      f'T, {rtt["lost"]} of {rtt["sent"]} never back); no run')
                cap = check_capacity(wall_config(t_wall, args.seconds, 'latched'), 'warn')
                if cap is not None:
                    print(f'        hybrid run would say: {cap.line()}')
                continue
            if tau > 1:
                notes.append(f'T = {ms:g} ms: tau = {tau} T, because round trip p99 '
                             f'{rtt["p99"] * 1e3:.3f} ms + floor p99 {f0["p99"] * 1e3:.3f} ms + '
                             f'a fine step {t_wall / FINE_STEPS * 1e3:.3f} ms = '
                             f'{need * 1e3:.3f} ms > T')
            cap = check_capacity(wall_config(t_wall, args.seconds, 'latched',
                                             tau_over_t=float(tau)), 'warn')
            if cap is not None:
                caps.append((ms, tau, cap))
            for k in range(args.repeats):
                for release in ('computer', 'latched'):
                    f = floor(t_wall)
                    r = loop_run(tmp, t_wall, args.seconds, release, tau_over_t=float(tau),
                                 tag=str(k))
                    excess = r['p99'] - tau - f['p99'] / t_wall
                    late = r['late'] if r['late'] is not None else -1
                    measured.setdefault(ms, []).append(
                        (r['cpu_plant'], r['cpu_computer'], r['cpu_recorder']))
                    print(f'{ms:7.4g} {rtt["p50"] * 1e3:6.3f}/{rtt["p99"] * 1e3:6.3f} {tau:4d} '
                          f'{release:9} {f["p99"] / t_wall:6.3f}/{f["max"] / t_wall:6.3f} '
                          f'{f["over_T"]:3d} {r["p50"]:5.2f}/{r["p99"]:5.2f}/{r["max"]:6.2f} '
                          f'{excess:6.3f} {r["missed"]:6d} {r["stale"]:5d} '
                          f'{late:6d} {r["states"]:>6}/{r["expected"]:<6} {r["lost"]:4d} '
                          f'{r["cpu_plant"]:4.2f}/{r["cpu_computer"]:4.2f}')
        if not args.no_guard:
            print()
            for t_wall, every in ((0.010, 1), (0.002, 1), (0.002, 5)):
                g = loop_run(tmp, t_wall, args.seconds, 'latched', guard='warn', every=every)
                p50, p99, reports, noted = g['guard']
                print(f'guard at T = {t_wall * 1e3:g} ms wall (latched), a verdict every '
                      f'{every} sample(s): compute per verdict p50 {p50:.3f} T, p99 {p99:.3f} T '
                      f'({reports} verdicts, {noted} samples only noted); missed {g["missed"]}, '
                      f'lost {g["lost"]}')
    for n in notes:
        print(n)
    if caps:
        print('\ncapacity estimate before the runs (hybrid_tools.capacity, as `hybrid run` '
              "makes it) against the runs' own CPU time (plant / computer / recorder, of a "
              'core; measured: each run of that period)')
        for ms, tau, cap in caps:
            sh = cap.shares
            got = '; '.join(f'{p:.2f} / {c:.2f} / {r:.2f}' for p, c, r in measured.get(ms, []))
            print(f'T = {ms:g} ms, tau {tau} T: projected {sh["analog_plant"]:.2f} / '
                  f'{sh["digital_computer"]:.2f} / {sh["hybrid_recorder"]:.2f} '
                  f'({cap.verdict}; holds up to {cap.holds_hz:.4g} Hz); measured {got}')
    print('\nfloor: a bare SCHED_FIFO thread sleeping to absolute deadlines at T, measured just '
          'before each run (p99 and max lateness in T; >T: wake-ups later than T); rtt: a DDS '
          'round trip between two SCHED_FIFO processes, one message per T; excess: delay p99 '
          '- tau - floor p99; late: outputs applied over T/2 after their due instant')


if __name__ == '__main__':
    main()
