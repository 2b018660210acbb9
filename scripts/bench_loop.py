"""
Benchmark of the distributed loop (not a test).

Prints, from one run:

* lockstep throughput (digital samples and loop messages per wall second) at the default
  fine rate (50 states per sample) and with the state published once per sample, against a
  plain DDS ping-pong between two processes measured in the same run;
* the wall time of one short lockstep run including process start and discovery;
* wall clock: the fastest sample rate held for HOLD seconds with no overrun, and the p99
  period error at T = 10 ms wall;
* messages lost in the recording at a 1 kHz state rate (from the sequence counters).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

from compensators import LoopConfig, RunConfig
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile
from hybrid_tools.analysis import timing
from hybrid_tools.launch import run_loop
from hybrid_tools.processes import DomainLock, ros_env
from hybrid_tools.recording import read_recording
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
LOOP_TOPICS = (tp.STATE, tp.CLOCK, tp.OUTPUT, tp.APPLIED)


def _stop(pong):
    """End the pong process: SIGTERM, and SIGKILL if it has not ended within 10 s."""
    pong.terminate()
    try:
        pong.wait(timeout=10)
    except subprocess.TimeoutExpired:       # seen once: never left behind, busy
        pong.kill()
        pong.wait()


def pingpong(seconds=5.0, fast_repair=True):
    """Round trips of a plain DDS ping-pong, with the runs' Fast DDS profile (default)."""
    with DomainLock() as lock, tempfile.TemporaryDirectory() as tmp:
        env = ros_env(lock.domain)
        if fast_repair:
            env[PROFILE_ENV] = write_profile(tmp)
        script = os.path.join(HERE, 'pingpong.py')
        pong = subprocess.Popen([sys.executable, script, 'pong'], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            out = subprocess.run([sys.executable, script, 'ping', str(seconds)],
                                 env=env, capture_output=True, text=True, timeout=120)
        finally:
            _stop(pong)
    return json.loads(out.stdout.strip().splitlines()[-1])


def paced_round_trip(period, seconds=3.0):
    """
    Round-trip times (s) of one message per ``period`` between two real-time processes.

    The DDS floor of a wall loop: a computer's output cannot take effect sooner after the
    state it answers than a ping-pong's round trip.  Returns pingpong.py's ``paced`` line.
    """
    with DomainLock() as lock, tempfile.TemporaryDirectory() as tmp:
        env = ros_env(lock.domain)
        env[PROFILE_ENV] = write_profile(tmp)
        script = os.path.join(HERE, 'pingpong.py')
        pong = subprocess.Popen([sys.executable, script, 'pong', 'rt'], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            out = subprocess.run([sys.executable, script, 'paced', repr(period), repr(seconds)],
                                 env=env, capture_output=True, text=True, timeout=120)
        finally:
            _stop(pong)
    return json.loads(out.stdout.strip().splitlines()[-1])


def lockstep_throughput(tmp, fine, n=20.0, cycles=40.0):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n, compensator='linear')
    run = RunConfig(loop=loop, clock='lockstep', cycles=cycles, fine_steps=fine)
    path = os.path.join(tmp, f'ls{fine}.mcap')
    s = run_loop(run, path)
    rec = read_recording(path)
    t = rec.state['log_time']
    span = t.max() - t.min()
    msgs = sum(rec.counts.get(k, 0) for k in LOOP_TOPICS)
    samples = rec.output['j'].size
    # CPU time per sample of each process (its own final report), where the time goes
    cpu = {st.get('node'): st['cpu_s'] for st in rec.status if 'cpu_s' in st}
    cpu['hybrid_recorder'] = (s.get('recorder_cpu') or {}).get('cpu_s')
    per_sample = {k: v / samples for k, v in cpu.items() if v is not None and samples}
    return {'fine_steps': fine, 'samples_per_s': samples / span,
            'loop_messages_per_s': msgs / span, 'run_wall_s': s['wall_seconds'],
            'loop_span_s': span, 'cpu_per_sample_s': per_sample}


def short_run(tmp):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=10.0, compensator='linear')
    run = RunConfig(loop=loop, clock='lockstep', cycles=1.0, fine_steps=10)
    ts = []
    for i in range(3):
        t0 = time.monotonic()
        run_loop(run, os.path.join(tmp, f'short{i}.mcap'))
        ts.append(time.monotonic() - t0)
    return min(ts), float(np.median(ts))


def wall_run(tmp, t_wall, hold, fine):
    # time scale 1; the sample period is t_wall problem seconds
    ma = -(2 * math.pi / (20 * t_wall)) ** 2          # 20 samples per cycle of wn
    # zeta = 0.5 with a one-sample delay: stable at 20 samples/cycle (limit 13.05), so the
    # run lasts the whole hold time
    loop = LoopConfig(mq=-1.0 * math.sqrt(-ma), ma=ma, period=t_wall, tau_over_t=1.0,
                      compensator='delay')
    cycles = hold / (20 * t_wall)
    run = RunConfig(loop=loop, clock='wall', cycles=cycles, fine_steps=fine, time_scale=1.0)
    path = os.path.join(tmp, f'wall{t_wall * 1e3:.1f}.mcap')
    run_loop(run, path, verify=False)      # overruns and missed frames are what is measured
    rec = read_recording(path)
    tm = timing(rec)
    diag = [d for d in rec.diagnostics if d['name'] == 'digital_computer'][-1]['values']
    return {'T_ms': t_wall * 1e3, 'overruns': tm.get('overruns'), 'missed': tm.get('missed'),
            'stale': tm.get('stale'),
            'period_p99_error_over_T': float(diag['period_error_p99']) / t_wall,
            'delay_p99_over_T': tm['delay']['p99'] / t_wall if tm['delay'] else None,
            'delay_p50_over_T': tm['delay']['p50'] / t_wall if tm['delay'] else None,
            'delay_max_over_T': tm['delay']['max'] / t_wall if tm['delay'] else None,
            'lost': tm['lost'], 'reordered': tm['reordered'],
            'state_rate': rec.counts.get(tp.STATE, 0) / (rec.state['t'].max() or 1),
            'states': rec.counts.get(tp.STATE, 0)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--hold', type=float, default=30.0, help='wall seconds per wall-clock rate')
    ap.add_argument('--skip-wall', action='store_true')
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pp = pingpong()
        print('DDS ping-pong (two processes, reliable, JointState): '
              f'{pp["messages_per_s"]:.0f} messages/s '
              f'({pp["round_trips_per_s"]:.0f} round trips/s)')
        for fine in (50, 1):
            r = lockstep_throughput(tmp, fine)
            print(f'lockstep, {fine:2d} state(s) per sample: '
                  f'{r["samples_per_s"]:8.1f} digital samples/s, '
                  f'{r["loop_messages_per_s"]:7.0f} loop messages/s '
                  f'({r["loop_messages_per_s"] / pp["messages_per_s"]:.2f} x ping-pong)')
        best, med = short_run(tmp)
        print('one short lockstep run (10 samples, start + discovery + run + close): '
              f'best {best:.2f} s, '
              f'median {med:.2f} s')
        if a.skip_wall:
            return
        held = None
        p99_10 = None
        for t_ms in (20.0, 10.0, 5.0, 2.0, 1.0):
            r = wall_run(tmp, t_ms * 1e-3, a.hold, fine=max(1, min(10, int(round(t_ms)))))
            ok = r['overruns'] == 0 and r['missed'] == 0
            print(f'wall T = {t_ms:4.1f} ms for {a.hold:.0f} s: overruns {r["overruns"]}, '
                  f'missed {r["missed"]}, '
                  f'stale {r["stale"]}, p99 |period error| {r["period_p99_error_over_T"]:.4f} T, '
                  f'p99 delay {r["delay_p99_over_T"]:.3f} T, state rate {r["state_rate"]:.0f}/s, '
                  f'lost {r["lost"]}')
            if ok:
                held = t_ms
            if t_ms == 10.0:
                p99_10 = r['period_p99_error_over_T']
            if not ok and t_ms < 10.0:
                break
        print(f'fastest wall sample rate held {a.hold:.0f} s with no overrun: '
              + (f'T = {held:g} ms ({1e3 / held:.0f} Hz)' if held else 'none of those tried'))
        if p99_10 is not None:
            print(f'p99 period error at T = 10 ms wall: {p99_10:.4f} T (aim < 0.25 T)')
        r = wall_run(tmp, 0.010, a.hold, fine=10)
        print(f'recording at a 1 kHz state rate ({r["states"]} states over {a.hold:.0f} s): '
              f'{r["lost"]} lost, {r["reordered"]} reordered')


if __name__ == '__main__':
    main()
