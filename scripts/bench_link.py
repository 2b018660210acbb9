"""
Benchmark of the loop's link across hosts (not a test; needs root for the namespaces).

Prints, from one invocation:

* rclpy ping-pong round trips per second (the loop topics' message type and QoS) on one host,
  across two network namespaces, and across them under 1 % and 5 % loss both ways, with Fast
  DDS's default protocol timers and with this project's fast-repair profile
  (``hybrid_common.dds``; aim: at 5 % loss at least half the loss-free rate);
* the realised release delay (p50, p99, max) and the late holds of a wall-clock run at
  T = 20 ms across hosts, without a fault and with 5 % loss both ways;
* the QoS table: wall runs across hosts at T = 100 ms wall, for each fault (none, 5 % loss,
  a 0.5 s outage) and each loop reader (reliable, history 5 000, with the fast-repair timers
  and with Fast DDS's default timers; reliable with a history of one; best effort): realised
  delay p50 / p99, late holds, outputs the plant never applied, and the outcome.
"""

import json
import os
import subprocess
import sys
import tempfile

from compensators import LoopConfig, RunConfig
from compensators.link import LinkFaults
from hybrid_tools.faults import LinkFaultsApplied
from hybrid_tools.launch import netns_env, run_loop
from hybrid_tools.netns import Netns
from hybrid_tools.processes import DomainLock, ros_env

HERE = os.path.dirname(os.path.abspath(__file__))
SECONDS = 5.0


def pingpong(tmp, hosts, link='', fast_repair=True):
    """Round trips per second of the ping-pong (``hosts``: 'local' or 'netns')."""
    ping = [sys.executable, os.path.join(HERE, 'pingpong.py'), 'ping', str(SECONDS)]
    pong = [sys.executable, os.path.join(HERE, 'pingpong.py'), 'pong']
    with DomainLock() as lock:
        env = ros_env(lock.domain)
        if hosts == 'local':
            p = subprocess.Popen(pong, env=env)
            try:
                out = subprocess.run(ping, env=env, capture_output=True, text=True, timeout=120)
            finally:
                p.terminate()
                p.wait()
            return json.loads(out.stdout)['round_trips_per_s']
        with Netns(lock.domain, ['plant', 'computer']) as net, \
                LinkFaultsApplied(net, LinkFaults.parse(link)):
            env = netns_env(env, tmp, fast_repair=fast_repair)
            p = subprocess.Popen(net.prefix('plant') + pong, env=env)
            try:
                out = subprocess.run(net.prefix('computer') + ping, env=env,
                                     capture_output=True, text=True, timeout=120)
            finally:
                p.terminate()
                p.wait()
            return json.loads(out.stdout)['round_trips_per_s']


def wall_delay(tmp, link):
    """Realised delay (p50, p99, max, in T) and late holds of a wall run at T = 20 ms."""
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    scale = loop.period / 0.020
    run = RunConfig(loop=loop, clock='wall', time_scale=scale, cycles=40.0, fine_steps=5,
                    hosts='netns', link=link)
    s = run_loop(run, os.path.join(tmp, f'wall{len(link)}.mcap'), force=True, verify=False)
    from hybrid_tools.analysis import timing
    from hybrid_tools.recording import read_recording
    tm = timing(read_recording(s['file']))
    d = tm['delay']
    return (d['p50'] / loop.period, d['p99'] / loop.period, d['max'] / loop.period,
            tm['late_holds'], d['n'])


def qos_row(tmp, link, reader, fast_repair):
    """One wall run across hosts at T = 100 ms wall; the QoS table's row."""
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    run = RunConfig(loop=loop, clock='wall', time_scale=loop.period / 0.1, cycles=10.0,
                    fine_steps=10, hosts='netns', link=link, loop_reader=reader)
    from hybrid_tools.analysis import timing
    from hybrid_tools.errors import RunFailed
    from hybrid_tools.recording import read_recording
    path = os.path.join(tmp, 'qos.mcap')
    try:
        s = run_loop(run, path, force=True, fast_repair=fast_repair)
        outcome = s['outcome']
    except RunFailed as e:
        outcome = 'FAILED: ' + str(e).split(' (logs')[0][:60]
    tm = timing(read_recording(path))
    d = tm['delay']
    return (d['p50'] / loop.period, d['p99'] / loop.period, tm['late_holds'], tm['not_applied'],
            d['n'], outcome)


def main():
    if os.geteuid() != 0:
        print('bench_link: needs root (network namespaces)', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        local = pingpong(tmp, 'local')
        print(f'ping-pong, one host: {local:.0f} round trips/s')
        for fast in (False, True):
            name = 'fast-repair profile' if fast else 'Fast DDS default timers'
            rates = [pingpong(tmp, 'netns', link, fast) for link in ('', 'loss=1', 'loss=5')]
            print(f'ping-pong across namespaces, {name}: clean {rates[0]:.0f}, 1 % loss '
                  f'{rates[1]:.1f}, 5 % loss {rates[2]:.1f} round trips/s '
                  f'(5 % loss at {rates[2] / rates[0]:.1%} of clean)')
        for link in ('', 'loss=5'):
            p50, p99, mx, holds, n = wall_delay(tmp, link)
            print(f'wall run across hosts at T = 20 ms, {link or "no fault"}: realised delay '
                  f'p50 {p50:.3f} T, p99 {p99:.3f} T, max {mx:.3f} T (nominal 1 T), late holds '
                  f'{holds} of {n} outputs')
        print('| fault | loop reader | delay p50 / p99 (T) | late holds | not applied | outcome |')
        print('|---|---|---|---:|---:|---|')
        for link in ('', 'loss=5', 'outage=5:0.5'):
            for reader, fast in (('reliable', True), ('reliable', False),
                                 ('reliable_newest', True), ('best_effort', True)):
                p50, p99, holds, lost, n, outcome = qos_row(tmp, link, reader, fast)
                name = reader + ('' if reader == 'best_effort' else
                                 ' (fast repair)' if fast else ' (default timers)')
                print(f'| {link or "none"} | {name} | {p50:.3f} / {p99:.3f} | {holds} | {lost} '
                      f'of {n} | {outcome} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
