"""
Benchmark of a moving delay and the computer's adaptation to it (not a test).

Prints, from one invocation:

* the cost of one ``model`` re-design in the computer node (wall seconds in that process,
  preemption included), p50, p99 and max, as a fraction of T, in a wall-clock run at
  T = 10 ms wall (linear prediction, M_Q = -1, 20 samples/cycle, tau/T rising from 1 to 2 over
  the run), and the same re-designs timed alone in this process;
* the delay estimate's error in that wall run (the computer's window estimate, made again from
  the recorded instants, against each sample's realised delay), its largest and its p99, in T;
  and the loop's missed and stale frames;
* the ``drift`` scenario (lockstep, real node processes): for each compensator and
  adaptation, the largest |z| of the design in use at the realised delay, the guard's first
  ALARM, and the error against the ideal continuous solution (alpha RMS and max).
"""

import os
import tempfile
import time

from compensators import LoopConfig, RunConfig
from compensators.adapt import DelayEstimate, redesign, with_advance
from compensators.schedule import DRIFT
from hybrid_tools.adaptreport import delay_track
from hybrid_tools.analysis import final_reports, timing
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
from hybrid_tools.scenario import run_scenario
import numpy as np


def wall_run(tmp):
    """Measure the re-design cost and the estimate's error in a wall run at T = 10 ms wall."""
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           schedule='tau=0:1,20:1,200:2')
    scale = loop.period / 0.010
    run = RunConfig(loop=loop, clock='wall', cycles=40.0, fine_steps=5, time_scale=scale,
                    adapt='model')
    path = os.path.join(tmp, 'wall.mcap')
    run_loop(run, path, verify=False, force=True)
    rec = read_recording(path)
    _, comp = final_reports(rec)
    tm = timing(rec)
    tr = delay_track(rec)
    ok = np.isfinite(tr['estimate']) & np.isfinite(tr['delay'])
    err = np.abs(tr['estimate'][ok] - tr['delay'][ok]) / loop.period
    per_wall = loop.period / scale
    node = tuple(comp.get(k, float('nan')) / per_wall
                 for k in ('redesign_p50', 'redesign_p99', 'redesign_max'))
    return {'node': node, 'redesigns': comp.get('redesigns', 0), 'samples': int(tr['j'].size),
            'err_max': float(err.max()), 'err_p99': float(np.percentile(err, 99)),
            'missed': tm.get('missed', 0), 'stale': tm.get('stale', 0),
            'alone': alone_cost(loop, per_wall)}


def alone_cost(loop, per_wall, n=200):
    """Time the same re-designs in this process alone: p50, p99 as a fraction of T."""
    rng = np.random.default_rng(3)
    cost = []
    for _ in range(n):
        ratio = rng.uniform(1.0, 2.0)
        est = DelayEstimate(delays=20, delay=ratio * loop.period, delay_se=0.0,
                            period=loop.period, period_se=0.0)
        t0 = time.perf_counter()
        redesign('model', with_advance(loop.held_gains(0.0), ratio + 0.5), est)
        cost.append(time.perf_counter() - t0)
    cost = np.array(cost) / per_wall
    return float(np.percentile(cost, 50)), float(np.percentile(cost, 99))


def main():
    with tempfile.TemporaryDirectory() as tmp:
        w = wall_run(tmp)
        print('A moving delay, wall clock at T = 10 ms wall (linear, M_Q = -1, 20 samples/cycle, '
              'tau/T 1 -> 2, adapt model):')
        print(f'  one model re-design in the node: p50 {w["node"][0]:.3f} T, p99 '
              f'{w["node"][1]:.3f} T, max {w["node"][2]:.3f} T ({w["redesigns"]} re-designs)')
        print(f'  the same re-designs alone in one process: p50 {w["alone"][0]:.3f} T, '
              f'p99 {w["alone"][1]:.3f} T')
        print(f'  delay estimate error (window 20): max {w["err_max"]:.3f} T, p99 '
              f'{w["err_p99"]:.3f} T over {w["samples"]} samples; missed {w["missed"]}, '
              f'stale {w["stale"]}')
        os.makedirs(os.path.join(tmp, 'drift'))
        summary = run_scenario('drift', os.path.join(tmp, 'drift'))
        print(f'\nThe drift scenario ({DRIFT}), lockstep:')
        print(f'  {"run":34} {"max |z|":>8} {"ALARM (s)":>10} {"alpha RMS":>10} '
              f'{"alpha max":>10}')
        for r in summary['runs']:
            alarm = '-' if r['first_alarm_t'] is None else f'{r["first_alarm_t"]:.2f}'
            print(f'  {r["label"]:34} {r["radius_max"]:8.4f} {alarm:>10} '
                  f'{r["error_rms_alpha"]:10.4g} {r["error_max_alpha"]:10.4g}')


if __name__ == '__main__':
    main()
