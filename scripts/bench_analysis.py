"""
Benchmark of the exact analysis (not a test).

Prints root-locus throughput (vectorised vs plain per-point loop, same computation) and the
wall time of `hybrid paper` (with and without figures).
"""

import math
import os
import subprocess
import sys
import tempfile
import time

from compensators import LoopConfig
from compensators.loop import eigenvalues
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def best(fn, reps=5):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main():
    print('root-locus throughput: eigenvalues of the exact loop matrix, 2000 points, 2..1000 '
          'samples/cycle (best of 5)')
    print(f'{"compensator":>14} {"states":>6} {"vectorised pts/s":>17} '
          f'{"plain loop pts/s":>17} {"ratio":>7}')
    for comp, tau in (('delay', 1.0), ('linear', 1.0), ('quadratic', 1.0), ('foh', 1.0),
                      ('input', 2.5), ('munroe:taps=6,degree=3', 1.0)):
        cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator=comp, tau_over_t=tau)
        n = np.geomspace(1000, 2, 2000)
        periods = 2 * math.pi / (cfg.wn * n)
        vec = best(lambda: eigenvalues(cfg, periods))
        plain = best(lambda: [eigenvalues(cfg, [t]) for t in periods], reps=2)
        a = eigenvalues(cfg, periods)
        b = np.vstack([eigenvalues(cfg, [t]) for t in periods])
        assert np.allclose(np.sort_complex(np.nan_to_num(a)), np.sort_complex(np.nan_to_num(b)),
                           atol=1e-9)
        print(f'{comp:>14} {a.shape[1]:6d} {n.size / vec:17.0f} {n.size / plain:17.0f} '
              f'{plain / vec:7.1f}')
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ)
        cmd = [sys.executable, '-m', 'hybrid_tools', 'paper', '--out', d]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        full = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(cmd + ['--no-figures'], check=True, capture_output=True, env=env)
        table = time.perf_counter() - t0
    print(f'hybrid paper (table + 5 figures, incl. interpreter start): {full:.2f} s')
    print(f'hybrid paper --no-figures (table only):                  {table:.2f} s')


if __name__ == '__main__':
    main()
