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
import signal
import subprocess
import sys
import time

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


def _session_pids(sid, pattern=None):
    cmd = ['pgrep', '-s', str(sid)] + (['-f', pattern] if pattern else [])
    return [int(v) for v in subprocess.run(cmd, capture_output=True, text=True).stdout.split()]


def _start_probed_run(out):
    return subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'run', *loop_args(4096),
                             '--cycles', '2', '--out', str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for(sid, pattern, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        pids = _session_pids(sid, pattern)
        if pids:
            return pids[0]
        time.sleep(0.05)
    raise AssertionError(f'no {pattern!r} process in {timeout:g} s')


def _nothing_left(sid, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and _session_pids(sid):
        time.sleep(0.1)
    return _session_pids(sid)


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_during_the_probe_ends_it_and_leaves_nothing(tmp_path, wall_clock, sig):
    # provenance: SIGTERM here ended the command silently (exit 143) and left the probe's
    # two processes running, and its temporary folder behind
    out = tmp_path / 'r.mcap'
    p = _start_probed_run(out)
    try:
        _wait_for(p.pid, 'hybrid_tools.capacity ping')
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == 'hybrid: interrupted', err
    assert _nothing_left(p.pid) == []
    assert not out.exists()


@pytest.mark.parametrize('role', ['ping', 'pong'])
def test_a_probe_process_that_dies_is_named_at_once(tmp_path, wall_clock, role):
    # provenance: a killed probe process hung the command ~32 s, then said "exit 0" and the
    # last line of a numpy warning
    out = tmp_path / 'r.mcap'
    p = _start_probed_run(out)
    try:
        pid = _wait_for(p.pid, f'hybrid_tools.capacity {role}')
        killed = time.monotonic()
        subprocess.run(['kill', '-KILL', str(pid)])
        _, err = p.communicate(timeout=60)
        took = time.monotonic() - killed
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"hybrid: error: the capacity probe's {role} process was killed "
                           'by SIGKILL'), err
    assert 'Traceback' not in err and took < 10.0, (took, err)
    assert _nothing_left(p.pid) == []
    assert not out.exists()


def test_a_stopped_probe_process_is_named_at_once(spawn):
    # provenance: a SIGSTOPped ping or pong hung the command for the whole 60 s timeout
    from hybrid_tools import capacity
    procs = {r: subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
             for r in ('ping', 'pong')}
    try:
        procs['pong'].send_signal(signal.SIGSTOP)
        t0 = time.monotonic()
        with pytest.raises(capacity.ProbeError, match="probe's pong process was stopped"):
            capacity._wait_both(procs, {}, timeout=20.0, stopped_for=0.3)
        assert time.monotonic() - t0 < 5.0
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
