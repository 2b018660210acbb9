"""
Lockstep recording under load: messages lost (must be 0) and the cost of the barrier.

Runs ``hybrid run -c linear --mq -1 -N 20 --cycles 60`` (60 001 plant states) on an idle
machine and with two busy-loop processes on both cores, and prints for each: wall time, states
per wall second, and messages lost per topic (from the sequence counters against each
publisher's final counter).
"""

import subprocess
import sys
import tempfile
import time

from compensators import LoopConfig, RunConfig
from hybrid_common import topics as tp
from hybrid_tools.analysis import timing
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording


def one(label, run, hogs):
    procs = [subprocess.Popen([sys.executable, '-c',
                               'import time\nt=time.time()+600\nwhile time.time()<t: pass'])
             for _ in range(hogs)]
    try:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.monotonic()
            s = run_loop(run, f'{d}/b.mcap')
            wall = time.monotonic() - t0
            rec = read_recording(s['file'])
            tm = timing(rec)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    lost = {k: v['lost'] for k, v in tm['messages'].items()}
    n = rec.counts[tp.STATE]
    print(f'| {label} | {wall:.1f} s | {n / wall:,.0f} | {n:,} | '
          + ', '.join(f'{k} {v}' for k, v in lost.items()) + ' |', flush=True)


def main():
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    run = RunConfig(loop=loop, clock='lockstep', cycles=60.0, fine_steps=50)
    print('| load | wall time | states/s | states recorded '
          '| lost (seq. counters vs final counters) |')
    print('|---|---:|---:|---:|---|')
    one('idle', run, 0)
    one('two busy-loop processes', run, 2)


if __name__ == '__main__':
    main()
