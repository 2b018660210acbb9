"""
A wall run the machine cannot hold is refused before it starts, from a measurement (issue 33).

``hybrid run --clock wall`` at 4096 samples per wall second with two fine steps: the probe
(two real processes over DDS, ``hybrid_tools.capacity.probe``) and the projection refuse it
with one line, exit 2, and no recording or folder made; on this 2-core kind of machine the
plant alone would need more than a core (``docs/measured.md``: 0.6-0.8 of a core at 1024 Hz).
At 500 Hz with ``--capacity warn`` the run goes ahead and its summary carries the estimate.
The probe's figures are checked for what they are (one message per T, each back or counted
lost, CPU per round positive); how close the projection comes to a run's own CPU time is
``scripts/bench_realtime``'s to print.
"""

import json
import math

from hybrid_tools.capacity import probe
import pytest


def loop_args(hz, fine=2):
    # 100 problem samples per second, time-scaled to ``hz`` per wall second; 200 per cycle
    wn = 2 * math.pi / (200 * 0.01)
    return ['--mq', f'{-wn:.12g}', '--ma', f'{-wn * wn:.12g}', '-T', '0.01', '-c', 'delay',
            '--clock', 'wall', '--time-scale', f'{hz / 100:g}', '--fine-steps', str(fine)]


def test_4096_hz_is_refused_before_anything_starts(tmp_path, cli, wall_clock):
    out = tmp_path / 'new' / 'r.mcap'
    r = cli('run', *loop_args(4096), '--cycles', '2', '--out', str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith('hybrid: error: capacity at T = 0.2441 ms wall (4096 Hz'), lines
    assert 'refused' in lines[-1] and 'holds up to' in lines[-1]
    assert 'Traceback' not in r.stderr
    assert not out.parent.exists()


def test_a_run_under_warn_carries_its_estimate(tmp_path, cli, wall_clock):
    out = tmp_path / 'r.mcap'
    r = cli('run', *loop_args(500), '--cycles', '0.5', '--capacity', 'warn',
            '--release', 'latched', '--json', '--out', str(out))
    # the run itself may end incomplete (a stale sample on a busy machine: exit 1, said);
    # what is checked is the estimate made before it, printed and, when it completes, kept
    assert r.returncode in (0, 1), r.stderr
    said = r.stderr.strip().splitlines()
    assert said[0].startswith('hybrid: ') and 'capacity at T = 2 ms wall (500 Hz' in said[0]
    assert out.exists()
    if r.returncode == 0:
        cap = json.loads(r.stdout.strip().splitlines()[-1])['capacity']
        assert cap['period'] == pytest.approx(0.002)
        assert cap['verdict'] in ('holds', 'warned', 'refused')
        assert set(cap['shares']) == {'analog_plant', 'digital_computer', 'hybrid_recorder'}
        assert all(v > 0 for v in cap['shares'].values())


def test_the_probe_sends_one_message_per_period_and_times_each(wall_clock):
    rtt, ping_cpu, pong_cpu = probe(0.002, seconds=0.5)
    assert rtt['sent'] == 250
    assert 0 <= rtt['lost'] <= rtt['sent']
    if rtt['lost'] < rtt['sent']:
        assert 0 < rtt['p50'] <= rtt['p99'] <= rtt['max'] < 5.0
    assert ping_cpu > 0 and pong_cpu > 0
