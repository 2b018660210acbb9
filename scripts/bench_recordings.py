"""
Benchmark of recording analysis (not a test).

Prints, from one run:

* analysis throughput (messages per second through `hybrid analyze`'s reading, decoding and
  analysis) against a plain iteration over the same file with the mcap reader;
* the wall time of a 23-point lockstep sweep (case III, M_Q = -1, 8:30:1 samples/cycle).
"""

import os
import tempfile
import time

from compensators import LoopConfig, RunConfig
from hybrid_tools.analysis import analyze
from hybrid_tools.campaign import measured_limit, run_sweep
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
from mcap.reader import make_reader


def best(fn, reps=3):
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
        path = os.path.join(tmp, 'big.mcap')
        run_loop(RunConfig(loop=loop, clock='lockstep', cycles=40, fine_steps=50), path)

        def plain():
            n = 0
            with open(path, 'rb') as fh:
                for _ in make_reader(fh).iter_messages():
                    n += 1
            return n

        def ours():
            analyze(read_recording(path))
        n = plain()
        t_plain = best(plain)
        t_ours = best(ours)
        print(f'recording: {n} messages ({os.path.getsize(path) / 1e6:.2f} MB)')
        print(f'plain mcap iteration:        {n / t_plain:10.0f} messages/s')
        print(f'hybrid analyze (read+decode+identify+error): {n / t_ours:10.0f} messages/s '
              f'({t_plain / t_ours:.2f} x plain)')
        loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=13, compensator='linear')
        base = RunConfig(loop=loop, clock='lockstep', cycles=12.0, fine_steps=50)
        grid = [float(v) for v in range(8, 31)]
        results, secs = run_sweep(base, grid, os.path.join(tmp, 'sweep'), progress=False)
        print(f'23-point lockstep sweep (8:30:1, 12 cycles, 50 states/sample, 2 runs at once): '
              f'{secs:.1f} s ({secs / len(grid):.2f} s per point); measured limit '
              f'{measured_limit(results)}')


if __name__ == '__main__':
    main()
