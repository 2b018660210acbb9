"""
Benchmark of the atlas and the advisor (not a test).

Prints, from one invocation:

* atlas points per second for a 4-state plant (``two-storey``, parameter ``k2``, linear and
  input compensation, tau/T = 1): each point's stability limit and accuracy bound as
  ``hybrid atlas`` computes them (every rate of a scan in one batched eigenvalue call), in one
  process and over the worker processes; against a plain per-point loop that builds and
  solves the same loop matrices one rate at a time (the same functions with a per-rate
  solver; aim: vectorised at least 10x the plain loop); both give the same limits and
  bounds, which is checked;
* the wall time of ``hybrid advise`` on the paper's range, M_Q from -0.2 to -2.0 at tau = T
  (three runs, the command as a user starts it; aim: under 5 s).
"""

import os
import statistics
import subprocess
import sys
import time

from compensators.atlas import atlas_grid, evaluate_point, point_loop
from compensators.loop import eigenvalues
from compensators.loopconfig import LoopConfig
from compensators.rates import accuracy_bound, stability_limit
from hybrid_tools.commands.design import evaluate_points
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def plain_solve(cfg, periods):
    """Eigenvalues one period at a time: the plain loop (NaN-padded to one width)."""
    rows = [eigenvalues(cfg, np.array([t]))[0] for t in np.atleast_1d(periods)]
    width = max(r.size for r in rows)
    return np.array([np.pad(r, (0, width - r.size), constant_values=np.nan) for r in rows])


def plain_point(cfg):
    """Stability limit and accuracy bound, the same functions solving one rate at a time."""
    return (stability_limit(cfg, solve=plain_solve).samples_per_cycle,
            accuracy_bound(cfg, solve=plain_solve).samples_per_cycle)


def main():
    loop = LoopConfig.make(plant='two-storey', samples_per_cycle=20)
    values = list(np.linspace(5.0e6, 2.0e7, 6))
    grid = atlas_grid(loop, 'k2', values, [1.0], ['linear', 'input'])
    print(f'atlas, plant two-storey (4 states), {len(grid)} points (k2 x linear, input; '
          'tau/T = 1):')
    t0 = time.perf_counter()
    pts = [evaluate_point(loop, p, v, tau, c) for c, p, v, tau in grid]
    t_vec = time.perf_counter() - t0
    jobs = min(4, os.cpu_count() or 1)
    t0 = time.perf_counter()
    pts_par = evaluate_points(loop, grid, jobs=jobs)
    t_par = time.perf_counter() - t0
    assert [p.to_dict() for p in pts] == [p.to_dict() for p in pts_par]
    few = grid[:3]
    t0 = time.perf_counter()
    plain = [plain_point(point_loop(loop, p, v, tau, c)) for c, p, v, tau in few]
    t_plain = time.perf_counter() - t0
    for (lim, bnd), pt in zip(plain, pts[:3]):
        assert (lim, bnd) == (pt.limit, pt.bound), ((lim, bnd), (pt.limit, pt.bound))
    rate_vec, rate_par, rate_plain = len(grid) / t_vec, len(grid) / t_par, len(few) / t_plain
    print(f'  plain per-rate loop:   {rate_plain:8.2f} points/s ({len(few)} points, '
          f'{t_plain:.1f} s; the same limits and bounds)')
    print(f'  vectorised, 1 process: {rate_vec:8.2f} points/s ({t_vec:.1f} s), '
          f'{rate_vec / rate_plain:.1f}x the plain loop')
    print(f'  vectorised, {jobs} workers: {rate_par:8.2f} points/s ({t_par:.1f} s), '
          f'{rate_par / rate_plain:.1f}x the plain loop (on {os.cpu_count()} cores)')
    times = []
    cmd = [sys.executable, '-m', 'hybrid_tools', 'advise', '--range', 'mq=-2.0:-0.2']
    for _ in range(3):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
        if p.returncode:
            print(p.stderr)
            return 1
    rec = [ln for ln in p.stdout.splitlines() if ln.startswith('recommended')]
    print(f"hybrid advise --range mq=-2.0:-0.2 (the paper's range, tau = T): wall "
          f'{statistics.median(times):.2f} s median of 3 ({", ".join(f"{t:.2f}" for t in times)})')
    print('  ' + (rec[0] if rec else p.stdout.strip().splitlines()[-1]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
