"""
Benchmark of early-run stalls in short wall-clock runs (not a test).

Runs ``--runs`` short wall runs (default 50 of 1.5 s at T = 2 ms, tau 2 T, the default
``computer`` release, two fine steps) one after another and prints, from each recording, the
lateness of every frame of the computer after its deadline, in T: pooled by when in the run
the frame fell (the first 0.1 s of wall time, 0.1-0.5 s, after 0.5 s), so a stall that
belongs to a run's start shows beside the steady state; how many runs had a frame later than
T/2 and than T, where their worst frame was, and whether a bare sleeper at the highest
real-time priority, a process beside each run, woke later than T/2 in the same run (its
window is longer than the run's: it also sees the processes start and end); missed frames,
stale samples, outputs applied late, and the outcomes; frames taken against the plant's
samples (a computer that began after the plant takes fewer); the five worst frames.
Beside them, the machine's floor (a bare SCHED_FIFO thread sleeping to absolute deadlines
at T) measured before the first run and after the last. Run it before and after a change
to the loop's start or its hygiene (the same script in a checkout of each commit) and
compare the two tables.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

from bench_realtime import floor, wall_config
from hybrid_tools.analysis import final_reports, timing
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np

#: the phases of a run a frame is counted in, by its nominal wall instant (s)
PHASES = ((0.0, 0.1), (0.1, 0.5), (0.5, math.inf))


#: the sleeper beside a run, a process of its own (in this one it would wait for this
#: process's GIL), sleeping to deadlines at SCHED_FIFO 90, above every thread of the loop
#: (at theirs it waited for them): late only when the machine is
_SLEEPER = """
import json, os, signal, sys, time
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))
except OSError:
    pass
period, stop, late = float(sys.argv[1]), [], []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
t0, k = time.monotonic(), 0
print('up', flush=True)
while not stop:
    k += 1
    left = t0 + k * period - time.monotonic()
    if left > 0:
        time.sleep(left)
    late.append(time.monotonic() - (t0 + k * period))
print(json.dumps({'max': max(late, default=0) / period,
                  'half': sum(x > 0.5 * period for x in late), 'n': len(late)}))
"""


class FloorBeside:
    """A bare real-time sleeper at T in a process of its own while a run goes."""

    def __init__(self, period):
        self.p = subprocess.Popen([sys.executable, '-c', _SLEEPER, repr(period)],
                                  stdout=subprocess.PIPE, text=True)
        self.p.stdout.readline()                 # 'up': sleeping from here

    def result(self):
        """Stop it; return ``{'max': T, 'half': wake-ups later than T/2, 'n'}``."""
        self.p.terminate()
        out, _ = self.p.communicate(timeout=10)
        return json.loads(out.strip().splitlines()[-1])


def one_run(tmp, k, t_wall, seconds, release, tau):
    """One short wall run; returns its frames' lateness (T) and wall instants, and counts."""
    run = wall_config(t_wall, seconds, release, tau_over_t=float(tau))
    path = os.path.join(tmp, f's{k}.mcap')
    beside = FloorBeside(t_wall)
    try:
        s = run_loop(run, path, verify=False, force=True)
    finally:
        floor = beside.result()
    rec = read_recording(path)
    tm = timing(rec)
    plant, _ = final_reports(rec)
    out = rec.output
    j = out['j'].astype(int)
    late = out['lateness'] / run.loop.period
    os.unlink(path)
    return {'j': j, 'late': late, 'when': j * t_wall, 'outcome': s['outcome'],
            'missed': tm.get('missed', 0), 'stale': tm.get('stale', 0),
            'late_outputs': (plant or {}).get('late_outputs', 0),
            'first_j': int(j.min()) if j.size else -1, 'frames': int(j.size),
            'samples': run.n_samples, 'floor_max': floor['max'], 'floor_half': floor['half']}


def floor_line(t_wall, seconds=3.0):
    """Return the floor's lateness p99 / max (T) and its wake-ups later than T, as a line."""
    f = floor(t_wall, seconds)
    return (f'p99 {f["p99"] / t_wall:.3f} T, max {f["max"] / t_wall:.3f} T, '
            f'{f["over_T"]} of {f["n"]} later than T')


def _pct(x, q):
    return float(np.percentile(x, q)) if x.size else math.nan


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--runs', type=int, default=50)
    p.add_argument('--seconds', type=float, default=1.5, help='wall seconds per run')
    p.add_argument('--period-ms', type=float, default=2.0, help='wall T per sample')
    p.add_argument('--tau', type=int, default=2, help='tau / T (whole)')
    p.add_argument('--release', choices=('computer', 'latched'), default='computer')
    args = p.parse_args()
    if args.runs < 1 or not 0.2 <= args.seconds <= 60 or not 0.5 <= args.period_ms <= 100 \
            or not 1 <= args.tau <= 8:
        p.error('--runs >= 1, --seconds 0.2-60, --period-ms 0.5-100, --tau 1-8')
    t_wall = args.period_ms / 1000.0
    print(f'{args.runs} wall runs of {args.seconds:g} s at T = {args.period_ms:g} ms, tau '
          f'{args.tau} T, {args.release} release, fine steps 2 (lateness of each frame after '
          'its deadline, in T)')
    print(f'floor before: {floor_line(t_wall)}')
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            runs.append(one_run(tmp, k, t_wall, args.seconds, args.release, args.tau))
    print(f'floor after:  {floor_line(t_wall)}')
    late = np.concatenate([r['late'] for r in runs])
    when = np.concatenate([r['when'] for r in runs])
    head = f'{"frames at":>14} {"frames":>7} {"p50":>6} {"p99":>6} {"p99.9":>6} {"max":>6} ' \
           f'{">T/2":>5} {">T":>4}'
    print(head + '\n' + '-' * len(head))
    for lo, hi in PHASES:
        sel = late[(when >= lo) & (when < hi)]
        name = f'{lo:g}-{hi:g} s' if math.isfinite(hi) else f'after {lo:g} s'
        print(f'{name:>14} {sel.size:7d} {_pct(sel, 50):6.3f} {_pct(sel, 99):6.3f} '
              f'{_pct(sel, 99.9):6.3f} {sel.max() if sel.size else math.nan:6.3f} '
              f'{int(np.sum(sel > 0.5)):5d} {int(np.sum(sel > 1.0)):4d}')
    worst = [(float(r['late'].max()), k, float(r['when'][r['late'].argmax()]))
             for k, r in enumerate(runs) if r['late'].size]
    over_half = [w for w in worst if w[0] > 0.5]
    over_t = [w for w in worst if w[0] > 1.0]
    early = sum(1 for w in over_half if w[2] < PHASES[0][1])
    outcomes = {}
    for r in runs:
        outcomes[r['outcome']] = outcomes.get(r['outcome'], 0) + 1
    print(f'runs with a frame later than T/2: {len(over_half)} of {len(runs)} ({early} of them '
          f'with their worst frame in the first {PHASES[0][1]:g} s); later than T: '
          f'{len(over_t)}')
    both = sum(1 for w in over_half if runs[w[1]]['floor_half'])
    print(f"a sleeper at SCHED_FIFO 90 beside each run, from its processes' start to their "
          f'end: max {max(r["floor_max"] for r in runs):.2f} T, wake-ups later than T/2 '
          f'{sum(r["floor_half"] for r in runs)} (in {sum(1 for r in runs if r["floor_half"])} '
          f'runs); of the runs with a frame later than T/2, {both} had one too')
    print(f'missed frames {sum(r["missed"] for r in runs)} (in '
          f'{sum(1 for r in runs if r["missed"])} runs), stale samples '
          f'{sum(r["stale"] for r in runs)}, outputs applied late '
          f'{sum(r["late_outputs"] or 0 for r in runs)}, runs whose first frame was not sample '
          f'0: {sum(1 for r in runs if r["first_j"] != 0)}; outcomes '
          + ', '.join(f'{v} {k}' for k, v in sorted(outcomes.items())))
    short = [r['samples'] - r['frames'] for r in runs]
    print(f'frames taken: {sum(r["frames"] for r in runs)} of the plant\'s '
          f'{sum(r["samples"] for r in runs)} samples, {min(short)}-{max(short)} short per run '
          '(more than the fewest: the computer began after the plant)')
    print('worst frames: ' + '; '.join(
        f'run {k} at {t * 1e3:.0f} ms: {v:.2f} T (floor max {runs[k]["floor_max"]:.2f} T)'
        for v, k, t in sorted(worst, reverse=True)[:5]))


if __name__ == '__main__':
    main()
