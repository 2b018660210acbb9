"""
Benchmark of the wall-clock loop at real-time hybrid simulation rates (not a test).

For T = 10, 5, 2 and 1 ms of wall time per sample (20 samples per cycle, tau = T, fine steps
2), it measures first the machine's floor at that period, a bare SCHED_FIFO thread sleeping to
absolute deadlines (its lateness p99 and max, and how many wake-ups came later than T), then a
wall run of the loop with each release (``computer``: the computer sends tau after the sample;
``latched``: it sends at once and the plant applies at the due instant), and prints: realised
delay p50 / p99 / max (from the plant's applied instants), the loop's excess (p99 - tau less
the floor's p99), period error p99, missed frames, stale samples, late outputs, recorded and
expected states, messages lost; and the guard's compute per verdict at 10 ms and at 2 ms,
judging every sample and every fifth (``guard_every``).
``--seconds S`` sets each run's length (default 10; the 2 ms aim is for 20).
"""

import argparse
import math
import os
import tempfile

from bench_scale import sleep_lateness
from compensators import LoopConfig, RunConfig
from hybrid_common import topics as tp
from hybrid_tools.analysis import final_reports, guard_final, timing
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np


def floor(period, seconds=3.0):
    """Lateness of a bare real-time thread sleeping to absolute deadlines at ``period``."""
    late, rt = sleep_lateness(seconds, period)
    return {'p99': float(np.percentile(late, 99)), 'max': float(late.max()),
            'over_T': int(np.sum(late > period)), 'n': int(late.size), 'rt': rt}


def loop_run(tmp, t_wall, seconds, release, guard='', every=1, spc=20, **launch):
    """
    One wall run at ``t_wall`` s per sample, ``spc`` samples per cycle; timing, integrity.

    ``launch`` are :class:`~hybrid_tools.launch.LaunchOptions` fields.
    """
    ma = -(2 * math.pi / (spc * t_wall)) ** 2          # time scale 1
    loop = LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=t_wall, tau_over_t=1.0,
                      compensator='delay')
    run = RunConfig(loop=loop, clock='wall', cycles=seconds / (spc * t_wall), fine_steps=2,
                    release=release, guard=guard, guard_every=every)
    path = os.path.join(tmp, f'w{t_wall * 1e3:g}{release}{guard}.mcap')
    s = run_loop(run, path, verify=False, force=True, **launch)
    rec = read_recording(path)
    tm = timing(rec)
    plant, _ = final_reports(rec)
    d = tm['delay'] or {}
    out = {'outcome': s['outcome'], 'p50': d.get('p50', math.nan) / t_wall,
           'p99': d.get('p99', math.nan) / t_wall, 'max': d.get('max', math.nan) / t_wall,
           'period_err_p99': (tm['period']['p99'] - t_wall) / t_wall if tm['period'] else None,
           'missed': tm.get('missed', 0), 'stale': tm.get('stale', 0),
           'late': (plant or {}).get('late_outputs'),
           'states': rec.counts.get(tp.STATE, 0), 'expected': run.n_states,
           'lost': tm['lost'], 'recorded': sum(rec.counts.values())}
    if guard:
        g = guard_final(rec)
        out['guard'] = (g['compute_p50'] / t_wall, g['compute_p99'] / t_wall, g['reports'],
                        g.get('noted', 0))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--seconds', type=float, default=10.0)
    args = p.parse_args()
    print(f'wall runs of {args.seconds:g} s, 20 samples/cycle, tau = T, fine steps 2 '
          '(delays in T)')
    head = (f'{"T":>6} {"release":9} {"floor p99/max":>14} {">T":>4} {"delay p50/p99/max":>19} '
            f'{"excess":>7} {"per.err":>7} {"missed":>6} {"stale":>5} {"late":>5} '
            f'{"states":>13} {"lost":>4}')
    print(head + '\n' + '-' * len(head))
    with tempfile.TemporaryDirectory() as tmp:
        for t_wall in (0.010, 0.005, 0.002, 0.001):
            for release in ('computer', 'latched'):
                f = floor(t_wall)
                r = loop_run(tmp, t_wall, args.seconds, release)
                excess = r['p99'] - 1.0 - f['p99'] / t_wall
                print(f'{t_wall * 1e3:4g}ms {release:9} {f["p99"] / t_wall:6.3f}/'
                      f'{f["max"] / t_wall:7.3f} {f["over_T"]:4d} '
                      f'{r["p50"]:5.2f}/{r["p99"]:5.2f}/{r["max"]:6.2f} {excess:7.3f} '
                      f'{r["period_err_p99"]:7.3f} {r["missed"]:6d} {r["stale"]:5d} '
                      f'{r["late"] if r["late"] is not None else "-":>5} '
                      f'{r["states"]:>6}/{r["expected"]:<6} {r["lost"]:4d}')
        print()
        for t_wall, every in ((0.010, 1), (0.002, 1), (0.002, 5)):
            g = loop_run(tmp, t_wall, args.seconds, 'latched', guard='warn', every=every)
            p50, p99, reports, noted = g['guard']
            print(f'guard at T = {t_wall * 1e3:g} ms wall (latched), a verdict every {every} '
                  f'sample(s): compute per verdict p50 {p50:.3f} T, p99 {p99:.3f} T '
                  f'({reports} verdicts, {noted} samples only noted); missed {g["missed"]}, '
                  f'lost {g["lost"]}')
    print('\nfloor: a bare SCHED_FIFO thread sleeping to absolute deadlines at T, measured just '
          'before each run (p99 and max lateness in T; >T: wake-ups later than T); excess: '
          'delay p99 - tau - floor p99')


if __name__ == '__main__':
    main()
