"""
The capacity estimate of a wall run (issue 33 item 3): refuse before the start, warn, or hold.

``hybrid_tools.capacity.estimate`` is pure: the probe's round trip and CPU per round, the
plant's step cost and the cores in, a projection out; here those inputs are stated (figures of
this 2-core machine's order: a probe round costs each process 0.3 ms of CPU, a plant step 20
us), so what is checked is the arithmetic and the verdicts, exactly.  The probe itself (real
processes over DDS) and the refusal through ``hybrid run`` are in
``tests/integration/test_capacity.py``.
"""

import math

from compensators import LoopConfig, RunConfig
from hybrid_tools.capacity import (CapacityError, check_capacity, estimate, PROBE_BELOW,
                                   REALTIME_SHARE, RECORD_SHARE, rounds_per_sample, SPREAD)
import pytest

GOOD = {'p50': 2e-4, 'p99': 4e-4, 'max': 6e-4, 'sent': 1000, 'lost': 0}
CPU = 3e-4          # a probe process's CPU seconds per round
STEP = 2e-5


def wall_run(hz, fine=2, tau=1.0, **kw):
    """Return a wall run of ``hz`` samples per wall second (100 Hz of problem time, scaled)."""
    t = 0.01
    ma = -(2 * math.pi / (20 * tau * t)) ** 2
    loop = LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=t, tau_over_t=tau, compensator='delay')
    return RunConfig(loop=loop, clock='wall', cycles=2.0, fine_steps=fine, time_scale=hz / 100,
                     **kw)


def test_shares_are_the_rounds_per_sample_times_a_round_plus_the_arithmetic():
    run = wall_run(1024)
    cap = estimate(run, GOOD, CPU, 2 * CPU, STEP, cores=2)
    c = 1.5 * CPU                               # the mean of the two processes' round
    k = rounds_per_sample(run)
    assert k['analog_plant'] == pytest.approx(0.8 + 0.1 * 2 + 0.35)    # the computer release
    assert cap.shares['analog_plant'] == pytest.approx(1024 * (k['analog_plant'] * c
                                                               + 2 * STEP))
    assert cap.shares['digital_computer'] == pytest.approx(1024 * 0.5 * c)
    assert cap.shares['hybrid_recorder'] == pytest.approx(1024 * 0.75 * c)
    assert 'stability_guard' not in cap.shares
    latched = estimate(wall_run(1024, release='latched'), GOOD, CPU, 2 * CPU, STEP, cores=2)
    assert latched.shares['analog_plant'] == pytest.approx(1024 * (1.0 * c + 2 * STEP))
    guarded = estimate(wall_run(1024, guard='warn', guard_every=4), GOOD, CPU, 2 * CPU, STEP,
                       cores=2, verdict=1e-3)
    assert guarded.shares['stability_guard'] == pytest.approx(1024 * (0.5 * c + 1e-3 / 4))


def test_a_rate_far_beyond_the_cores_is_refused_and_names_what_would_hold():
    cap = estimate(wall_run(4096), GOOD, CPU, CPU, STEP, cores=2)
    assert cap.verdict == 'refused'
    assert any('analog_plant would need' in r for r in cap.refuse)
    assert cap.holds_hz < 4096
    line = cap.line()
    assert 'refused' in line and f'up to {cap.holds_hz:.4g} Hz' in line and '4096 Hz' in line


@pytest.mark.parametrize('hz', [200, 500, 1024, 2000, 4096, 8192])
@pytest.mark.parametrize('guard', ['', 'warn'])
def test_holds_hz_is_where_the_verdict_changes(hz, guard):
    cap = estimate(wall_run(hz, guard=guard), GOOD, CPU, CPU, STEP, cores=2)
    lim = cap.holds_hz
    below = estimate(wall_run(lim * 0.99, guard=guard), GOOD, CPU, CPU, STEP, cores=2)
    above = estimate(wall_run(lim * 1.01, guard=guard), GOOD, CPU, CPU, STEP, cores=2)
    assert below.verdict == 'holds'
    assert above.verdict in ('warned', 'refused')
    # the limit is a property of the machine's figures, not of the rate asked
    assert lim == pytest.approx(below.holds_hz, rel=1e-5)


def test_the_recorder_falling_behind_warns_and_does_not_refuse():
    # a run whose real-time processes fit but everything together passes RECORD_SHARE
    for hz in range(100, 5000, 10):
        cap = estimate(wall_run(hz), GOOD, CPU, CPU, STEP, cores=2)
        if cap.verdict != 'holds':
            break
    assert cap.verdict == 'warned', cap.line()
    assert sum(cap.shares.values()) * (1 + SPREAD) > RECORD_SHARE * 2
    assert 'other work' not in cap.warn[-1]
    rt = [v for k, v in cap.shares.items() if k != 'hybrid_recorder']
    assert max(rt) * (1 + SPREAD) <= REALTIME_SHARE and 'recorder' in cap.warn[-1]


def test_a_process_within_its_core_but_not_with_the_spread_is_warned_not_refused():
    # provenance: 1024 Hz latched, tau 3 T was projected at 0.94 of a core for the plant with
    # the upper-edge calibration and refused, and held (delay 3.00 T, 2 missed frames)
    for hz in range(100, 8000, 10):
        cap = estimate(wall_run(hz, release='latched'), GOOD, 2 * CPU, 2 * CPU, STEP, cores=4)
        if cap.verdict != 'holds':
            break
    assert cap.verdict == 'warned', cap.line()
    plant = cap.shares['analog_plant']
    assert plant <= REALTIME_SHARE < plant * (1 + SPREAD)
    assert f'analog_plant may need up to {plant * (1 + SPREAD):.2f} of a core' in cap.warn[0]
    over = estimate(wall_run(hz * REALTIME_SHARE / plant * 1.01, release='latched'), GOOD,
                    2 * CPU, 2 * CPU, STEP, cores=4)
    assert over.verdict == 'refused' and 'analog_plant would need' in over.refuse[0]


def test_other_work_on_the_machine_lowers_what_holds_and_is_named():
    idle = estimate(wall_run(500), GOOD, CPU, CPU, STEP, cores=2)
    busy = estimate(wall_run(500), dict(GOOD, others=0.8), CPU, CPU, STEP, cores=2)
    assert busy.shares == idle.shares
    assert busy.holds_hz < idle.holds_hz
    total = sum(busy.shares.values()) * (1 + SPREAD)
    assert (busy.verdict == 'warned') == (total + 0.8 > RECORD_SHARE * 2)
    if busy.warn:
        assert 'beside 0.80 busy with other work' in busy.warn[-1]
    unknown = estimate(wall_run(500), dict(GOOD, others=None), CPU, CPU, STEP, cores=2)
    assert unknown.holds_hz == idle.holds_hz


def test_the_machines_busy_time_is_the_kernels_exact_count(tmp_path, monkeypatch):
    # provenance: /proc/stat's sampled ticks charged a 500 Hz probe 1.2 cores it did not use
    # (one probe in three, 2026-12-22); the cgroup's usage counts run time exactly
    from hybrid_tools import capacity
    v1, v2 = tmp_path / 'cpuacct.usage', tmp_path / 'cpu.stat'
    v1.write_text('2500000000\n')
    v2.write_text('usage_usec 7000000\nuser_usec 5000000\n')
    monkeypatch.setattr(capacity, '_CPU_USAGE', ((str(v1), 1e-9), (str(v2), 1e-6)))
    assert capacity._busy_s() == pytest.approx(2.5)
    v1.write_text('damaged')
    assert capacity._busy_s() == pytest.approx(7.0)
    monkeypatch.setattr(capacity, '_CPU_USAGE', ((str(tmp_path / 'none'), 1e-9),))
    assert capacity._busy_s() is None


@pytest.mark.parametrize('rtt,why', [
    (dict(GOOD, lost=3), 'never came back'),
    (dict(GOOD, p99=5e-3), 'round trip alone'),
])
def test_a_round_trip_that_cannot_carry_the_rate_refuses(rtt, why):
    cap = estimate(wall_run(500), rtt, CPU, CPU, STEP, cores=2)
    assert cap.verdict == 'refused' and any(why in r for r in cap.refuse)


def test_check_measures_only_fast_wall_runs_and_refuses_with_exit_2():
    calls = []

    def measure(period):
        calls.append(period)
        return GOOD, CPU, CPU

    lock = RunConfig(loop=wall_run(4096).loop, clock='lockstep', cycles=1.0, fine_steps=2)
    assert check_capacity(lock, measure=measure) is None
    slow = wall_run(1 / (PROBE_BELOW * 1.01))
    assert check_capacity(slow, measure=measure) is None
    assert check_capacity(wall_run(4096), 'off', measure=measure) is None
    assert calls == []
    with pytest.raises(CapacityError, match='refused.*--capacity warn'):
        check_capacity(wall_run(4096), measure=measure)
    cap = check_capacity(wall_run(4096), 'warn', measure=measure)
    assert cap.verdict == 'refused'
    # each refusal probed twice: at the rate asked, then at the rate the first said holds
    assert calls[0::2] == [pytest.approx(1 / 4096)] * 2
    assert calls[3] == pytest.approx(1 / cap.holds_probed_at)
    assert f'(from a round cost probed at {cap.holds_probed_at:.4g} Hz)' in cap.line()
    # time-scaled: the wall period decides, not the problem period
    scaled = RunConfig(loop=wall_run(100).loop, clock='wall', cycles=2.0, fine_steps=2,
                       time_scale=100.0 / 4096)
    assert check_capacity(scaled, 'warn', measure=measure) is None    # 0.41 s per sample
    fast = RunConfig(loop=wall_run(100).loop, clock='wall', cycles=2.0, fine_steps=2,
                     time_scale=40.96)
    assert check_capacity(fast, 'warn', measure=measure).period == pytest.approx(1 / 4096)
    with pytest.raises(CapacityError, match='--capacity must be'):
        check_capacity(wall_run(4096), 'maybe', measure=measure)


# ---- through the command line (the probe stood in for: no process starts) -----------------

def _loop_args(hz):
    wn = 2 * math.pi / (200 * 0.01)
    return ['--mq', f'{-wn:.12g}', '--ma', f'{-wn * wn:.12g}', '-T', '0.01', '-c', 'delay',
            '--clock', 'wall', '--time-scale', f'{hz / 100:g}', '--fine-steps', '2']


@pytest.mark.parametrize('command,extra', [
    ('run', ['--out', 'new/r.mcap']),
    ('sweep', ['--out', 'new/sw']),
])
def test_a_refusal_is_one_line_exit_2_and_makes_nothing(hybrid_main, monkeypatch, tmp_path,
                                                        command, extra):
    import hybrid_tools.capacity as capacity
    monkeypatch.setattr(capacity, 'probe', lambda period: (dict(GOOD, lost=7), CPU, CPU))
    monkeypatch.chdir(tmp_path)
    args = _loop_args(4096)
    if command == 'sweep':            # a grid: the point at 4096 Hz is refused before any runs
        args = [a if a != '-T' else '-N' for a in args]
        args[args.index('-N') + 1] = '10,20'
    r = hybrid_main(command, *args, '--cycles', '1', *extra)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count('\n') == 1 and r.stderr.startswith('hybrid: error: capacity at T')
    assert '7 of 1000 probe messages' in r.stderr and '--capacity warn' in r.stderr
    assert not (tmp_path / 'new').exists()


def test_a_probe_that_cannot_run_is_one_line_exit_1(hybrid_main, monkeypatch, tmp_path):
    import hybrid_tools.capacity as capacity

    def broken(period):
        raise capacity.ProbeError('the capacity probe failed (exit 1): no DDS here')
    monkeypatch.setattr(capacity, 'probe', broken)
    monkeypatch.chdir(tmp_path)
    r = hybrid_main('run', *_loop_args(4096), '--cycles', '1', '--out', 'r.mcap')
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        'hybrid: error: the capacity probe failed (exit 1): no DDS here (--capacity off starts '
        'the run without it)')
    assert not (tmp_path / 'r.mcap').exists()
