"""
Benchmark of the stability guard (not a test).

Prints, from one invocation:

* the guard node's compute time per sample (CPU time of the judgement; and the wall time it
  took, preemption included), p50 and p99, as a fraction of the sample period, in a guarded
  wall-clock run at T = 10 ms wall (aim: p99 under 0.2 T), and the loop's missed and stale
  frames with and without the guard; then the same judgements replayed in one process from
  that run's recording (the cost of the judgement itself, without the other three processes
  on the two cores);
* the helicopter scenario (quadratic prediction, 16 samples/cycle, M_Q from -0.2 to -1.0),
  as a guarded lockstep run: first WARN and ALARM, the model's crossing, overload, and the
  warning's lead time before overload in cycles;
* false alarms: verdicts other than OK over every compensator's stable run (1.5 times its
  stability limit, M_Q = -0.2 and -1.0, 12 cycles), from the reference simulation fed to the
  same guard (aim: 0).
"""

import math
import os
import tempfile
import time

from compensators import LoopConfig, roots, RunConfig, stability_limit
from compensators.guard import GuardSettings, StabilityGuard
from compensators.schedule import HELICOPTER
from compensators.search import bisect
from compensators.sim import simulate
from hybrid_tools.analysis import guard_final, timing
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np

COMPENSATORS = ('delay', 'linear', 'quadratic', 'miura-iwata', 'foh', 'input',
                'munroe:taps=4,degree=2', 'corrected:mq=0,ma=-0.5', 'coeffs:1.8,-0.8')


def wall_cost(tmp):
    """Guard cost at T = 10 ms wall, and the loop's missed/stale frames with and without it."""
    base = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    scale = base.period / 0.010                           # 10 ms of wall time per period
    out = {}
    for guard in ('', 'warn'):
        run = RunConfig(loop=base, clock='wall', cycles=30.0, fine_steps=5, time_scale=scale,
                        guard=guard)
        path = os.path.join(tmp, f'wall{guard}.mcap')
        run_loop(run, path, verify=False, force=True)     # the frames are counted, not judged
        rec = read_recording(path)
        tm = timing(rec)
        out[guard or 'none'] = (tm.get('missed', 0), tm.get('stale', 0), rec.output['j'].size)
        if guard:
            g = guard_final(rec)
            period_wall = base.period / scale
            out['cost'] = tuple(g[k] / period_wall for k in ('compute_p50', 'compute_p99',
                                                             'latency_p50', 'latency_p99'))
            out['reports'] = g['reports']
            out['replay'] = tuple(v / period_wall for v in replay_cost(rec))
    return out


def replay_cost(rec):
    """CPU time per judgement (p50, p99) of the recorded run's samples, judged in this process."""
    g = StabilityGuard(rec.config.loop, GuardSettings.for_clock('wall'))
    g.warm_up()
    o, ap = rec.output, rec.applied
    applied = dict(zip(ap['j'].astype(int), ap['t_applied']))
    cost = []
    for k in np.argsort(o['j'], kind='stable'):
        j = int(o['j'][k])
        if j - 1 in applied:
            g.add_applied(j - 1, applied[j - 1])
        c0 = time.thread_time()
        g.add_sample(j, o['t_sample'][k], o['Q'][k], o['alpha'][k], o['m'][k])
        cost.append(time.thread_time() - c0)
    return float(np.percentile(cost, 50)), float(np.percentile(cost, 99))


def crossing(loop, lo, hi):
    lo, hi = bisect(lambda t: not roots(loop.at(t)).stable, lo, hi, steps=50)
    return 0.5 * (lo + hi)


def scenario(tmp):
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    run = RunConfig(loop=loop, clock='lockstep', cycles=25.0, fine_steps=10, guard='warn')
    s = run_loop(run, os.path.join(tmp, 'heli.mcap'))
    g = s['recording'].guard
    warn = float(g['t'][np.argmax(g['level'] >= 1)])
    alarm = float(g['t'][np.argmax(g['level'] >= 2)])
    over = s.get('overload_at')
    cyc = loop.wn / (2 * math.pi)
    return warn, alarm, crossing(loop, 40.0, 80.0), over, (over - warn) * cyc, loop


def false_alarms():
    total, bad = 0, 0
    for comp in COMPENSATORS:
        for mq in (-0.2, -1.0):
            base = LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp)
            lim = stability_limit(base).samples_per_cycle
            loop = base.with_samples_per_cycle(1.5 * lim if lim else 20.0)
            n = int(12 * loop.samples_per_cycle)
            tr = simulate(loop, n)
            g = StabilityGuard(loop, nominal_timing=True)
            for j in range(tr.t.size):
                total += 1
                bad += g.add_sample(j, tr.t[j], tr.q[j], tr.alpha[j], tr.m[j]).level != 'OK'
    return bad, total


def main():
    with tempfile.TemporaryDirectory() as tmp:
        w = wall_cost(tmp)
        p50, p99, l50, l99 = w['cost']
        print(f'guard compute (CPU) per sample, wall T = 10 ms ({w["reports"]} samples): '
              f'p50 {p50:.3f} T, p99 {p99:.3f} T (aim p99 < 0.2 T); wall time per judgement '
              f'(with preemption) p50 {l50:.3f} T, p99 {l99:.3f} T; the loop missed / stale / '
              'samples: '
              f'{w["none"][0]} / {w["none"][1]} / {w["none"][2]} without the guard, '
              f'{w["warn"][0]} / {w["warn"][1]} / {w["warn"][2]} with it; the same judgements '
              f'replayed in one process: p50 {w["replay"][0]:.3f} T, p99 {w["replay"][1]:.3f} T')
        warn, alarm, cross, over, lead, loop = scenario(tmp)
        print(f'helicopter (quadratic, 16 samples/cycle, {HELICOPTER}): first WARN at '
              f'{warn:.2f} s (M_Q {loop.gains_at(warn)[0]:.3f}), model crossing at {cross:.2f} s '
              f'(M_Q {loop.gains_at(cross)[0]:.3f}), first ALARM at {alarm:.2f} s, overload at '
              f'{over:.2f} s: warning {lead:.1f} cycles before overload')
    bad, total = false_alarms()
    print(f'false alarms over {len(COMPENSATORS)} compensators x 2 dampings at 1.5 x their '
          f'limit: {bad} of {total} verdicts not OK (aim 0)')


if __name__ == '__main__':
    main()
