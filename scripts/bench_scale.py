"""
Benchmark of measured sweeps at scale (not a test): the figures of issues 12 and 33, in one run.

Prints, all measured in the same run on this machine:

* a plain DDS ping-pong between two processes (round trips per second);
* lockstep digital samples per second at the default fine rate, and their ratio to the
  round trips (aim: at least 0.5, issue 33 item 7; issue 12 asked 0.25);
* the 23-point lockstep sweep (case III, M_Q = -1, 8:30:1 samples per cycle, 12 cycles, 2 points
  at once) on fresh processes per point and on reused ones, and for each the seconds per point
  divided by (samples per point / round trips per second) (aim on reused processes: at most
  3, issue 33 item 7; issue 12 asked 5);
* the realised delay (sample to the plant applying the output) at T = 10 ms wall, p50 and p99
  over T (aim: p99 at most 1.1 T), beside the machine's own floor: how late a bare real-time
  (SCHED_FIFO) thread that does nothing but sleep to 10 ms deadlines wakes, p50 and p99, and
  how often a real-time thread that never sleeps (a busy loop reading the clock) loses its
  CPU for more than 1 ms (on a virtual machine: its host takes the virtual core away), which
  no code of the loop can avoid.
"""

import argparse
import contextlib
import os
import tempfile
import time

from bench_loop import lockstep_throughput, pingpong, wall_run
from compensators import LoopConfig, RunConfig
from hybrid_tools.campaign import measured_limit, run_sweep
from hybrid_tools.recording import read_recording
import numpy as np

GRID = [float(v) for v in range(8, 31)]


def sweep(tmp, reuse):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=13, compensator='linear')
    base = RunConfig(loop=loop, clock='lockstep', cycles=12.0)
    out = os.path.join(tmp, 'reused' if reuse else 'fresh')
    results, secs = run_sweep(base, GRID, out, progress=False, reuse=reuse)
    failed = sum(1 for r in results if r.get('error'))
    samples = [read_recording(r['file']).output['j'].size for r in results if not r.get('error')]
    return secs, float(np.mean(samples)), failed, measured_limit(results), base.fine_steps


@contextlib.contextmanager
def _realtime():
    """Run the block at SCHED_FIFO priority 20 where allowed; yield whether it is."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        rt = True
    except (AttributeError, OSError):
        rt = False
    try:
        yield rt
    finally:
        if rt:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def sleep_lateness(seconds, period):
    """Return each wake-up's lateness (s) of a real-time thread sleeping to deadlines; rt."""
    late = []
    with _realtime() as rt:
        t0 = time.monotonic()
        for k in range(1, int(seconds / period) + 1):
            left = t0 + k * period - time.monotonic()
            if left > 0:
                time.sleep(left)
            late.append(time.monotonic() - (t0 + k * period))
    return np.array(late), rt


def timer_floor(seconds, period=0.010):
    """Lateness (s) of a bare real-time thread sleeping to absolute deadlines: p50, p99."""
    late, rt = sleep_lateness(seconds, period)
    return float(np.percentile(late, 50)), float(np.percentile(late, 99)), rt


def cpu_gaps(seconds, gap=0.001):
    """
    Count how often a real-time busy loop loses its CPU for over ``gap`` s; longest; share.

    The thread reads the monotonic clock in a loop and never sleeps: a step between two
    readings longer than ``gap`` is time the thread was not running although it wanted to.
    """
    lost = []
    with _realtime() as rt:
        t0 = prev = time.monotonic()
        while prev - t0 < seconds:
            now = time.monotonic()
            if now - prev > gap:
                lost.append(now - prev)
            prev = now
    return len(lost), max(lost, default=0.0), sum(lost) / seconds, rt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--hold', type=float, default=20.0,
                    help='wall seconds of the T = 10 ms run (default 20)')
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pp = pingpong()
        rt = pp['round_trips_per_s']
        print(f'DDS ping-pong (two processes, reliable, JointState): {rt:.0f} round trips/s')
        ls = lockstep_throughput(tmp, RunConfig.fine_steps)
        ratio = ls['samples_per_s'] / rt
        print(f'lockstep at the default fine rate ({RunConfig.fine_steps} states per sample): '
              f'{ls["samples_per_s"]:.0f} digital samples/s = {ratio:.2f} x the round trips/s '
              f'(aim >= 0.5)')
        cpu = sorted(ls['cpu_per_sample_s'].items())
        print('  CPU per sample: ' + ', '.join(f'{k} {v * 1e3:.2f} ms' for k, v in cpu))
        for reuse in (False, True):
            secs, per, failed, lim, fine = sweep(tmp, reuse)
            cost = (secs / len(GRID)) / (per / rt)
            print(f'23-point lockstep sweep on {"reused" if reuse else "fresh"} processes: '
                  f'{secs:.1f} s ({secs / len(GRID):.2f} s per point of {per:.0f} samples, '
                  f'{failed} failed, measured limit {lim}); per-point ratio {cost:.1f}'
                  + (' (aim <= 3)' if reuse else ''))
        w = wall_run(tmp, 0.010, a.hold, fine=10)
        p50, p99, mx = w['delay_p50_over_T'], w['delay_p99_over_T'], w['delay_max_over_T']
        print(f'wall clock, T = 10 ms, tau = T, {a.hold:.0f} s: realised delay p50 {p50:.3f} T, '
              f'p99 {p99:.3f} T, max {mx:.3f} T (aim: p99 <= 1.1 T)')
        f50, f99, rt = timer_floor(min(a.hold, 10.0))
        print(f'machine floor: a bare {"SCHED_FIFO" if rt else "ordinary (no real-time)"} '
              f'thread sleeping to 10 ms deadlines wakes late by p50 {f50 * 1e3:.2f} ms, '
              f'p99 {f99 * 1e3:.2f} ms ({f99 / 0.010:.2f} T)')
        n, longest, share, rt = cpu_gaps(5.0)
        print(f'machine floor: a {"SCHED_FIFO" if rt else "ordinary (no real-time)"} thread '
              f'that never sleeps lost its CPU for more than 1 ms {n} times in 5 s, longest '
              f'{longest * 1e3:.1f} ms ({longest / 0.010:.1f} T), {share:.1%} of the time')


if __name__ == '__main__':
    main()
