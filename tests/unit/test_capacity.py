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
    assert sum(cap.shares.values()) * SPREAD[1] > RECORD_SHARE * 2
    assert 'other work' not in cap.warn[-1]
    rt = [v for k, v in cap.shares.items() if k != 'hybrid_recorder']
    assert max(rt) * SPREAD[1] <= REALTIME_SHARE and 'recorder' in cap.warn[-1]


def test_only_a_run_beyond_the_limit_at_the_spreads_low_end_is_refused():
    # provenance: 1024 Hz latched, tau 3 T was projected at 0.94 of a core for the plant with
    # an upper-edge calibration and refused, and held (delay 3.00 T, 2 missed frames); the
    # same guarded command was refused once and warned three times as the probe moved
    low, high = SPREAD
    for hz in range(100, 8000, 10):
        cap = estimate(wall_run(hz, release='latched'), GOOD, 2 * CPU, 2 * CPU, STEP, cores=4)
        if cap.verdict != 'holds':
            break
    assert cap.verdict == 'warned', cap.line()
    plant = cap.shares['analog_plant']
    assert plant * high > REALTIME_SHARE >= plant * high * 0.99
    assert f'analog_plant may need up to {plant * high:.2f} of a core' in cap.warn[0]
    edges = ((REALTIME_SHARE / low * 0.99, 'warned'), (REALTIME_SHARE / low * 1.01, 'refused'))
    for k, want in edges:
        # the plant projected at k of a core (its share is linear in the rate)
        near = estimate(wall_run(hz * k / plant, release='latched'), GOOD, 2 * CPU, 2 * CPU,
                        STEP, cores=4)
        assert near.shares['analog_plant'] == pytest.approx(k, rel=1e-9)
        assert near.verdict == want, near.line()
    assert 'analog_plant would need' in near.refuse[0] and 'times their projection' in \
        near.refuse[0]


def test_other_work_on_the_machine_lowers_what_holds_and_is_named():
    idle = estimate(wall_run(500), GOOD, CPU, CPU, STEP, cores=2)
    busy = estimate(wall_run(500), dict(GOOD, others=0.8), CPU, CPU, STEP, cores=2)
    assert busy.shares == idle.shares
    assert busy.holds_hz < idle.holds_hz
    total = sum(busy.shares.values()) * SPREAD[1]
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
    named = '-N 10: ' if command == 'sweep' else ''        # a sweep's line names its point
    assert r.stderr.count('\n') == 1, r.stderr
    assert r.stderr.startswith(f'hybrid: error: {named}capacity at T'), r.stderr
    assert '7 of 1000 probe messages' in r.stderr and '--capacity warn' in r.stderr
    assert 'projected CPU' not in r.stderr       # a probe that lost messages projects nothing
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


def test_a_probe_with_nothing_back_is_said_plainly_and_its_json_is_strict():
    import json
    lost = dict(GOOD, p50=None, p99=None, max=math.inf, lost=1000)
    cap = estimate(wall_run(500), lost, CPU, 1e3 * CPU, STEP, cores=2)
    assert cap.verdict == 'refused' and '1000 of 1000 probe messages' in cap.refuse[0]
    assert 'p50 - / p99 - ms' in cap.line() and 'holds up to' not in cap.line()
    text = json.dumps(cap.as_dict(), allow_nan=False)
    assert '"p99": null' in text and '"max": null' in text


def test_the_probe_sends_at_most_max_probe_messages():
    from hybrid_tools.capacity import _messages, MAX_PROBE_MESSAGES
    assert _messages(1e-3, 1.0) == 1000
    assert _messages(1e-8, 1.0) == MAX_PROBE_MESSAGES     # was 1e8 messages, 3 GB, a hang
    assert _messages(10.0, 1.0) == 1


def test_the_line_names_a_guard_and_says_when_no_rate_holds():
    cap = estimate(wall_run(1024, guard='warn', guard_every=4), dict(GOOD, others=1.9), CPU,
                   CPU, STEP, cores=2, verdict=1e-4)
    line = cap.line()
    assert 'guard warn every 4 sample(s)' in line and '2 fine steps' in line
    assert cap.holds_hz == 0.0 and 'no rate holds beside the other work measured now' in line
    one = estimate(wall_run(300, fine=1), dict(GOOD, others=0.6), CPU, CPU, STEP, cores=2)
    assert '1 fine step,' in one.line()
    if 1.0 <= one.holds_hz < 1 / PROBE_BELOW:
        assert 'beside the other work measured now, holds up to' in one.line()
        assert 'starts unprobed' in one.line()


def _counting_probe(monkeypatch):
    import hybrid_tools.capacity as capacity
    calls = []

    def measure(period):
        calls.append(period)
        return GOOD, CPU, CPU
    monkeypatch.setattr(capacity, 'probe', measure)
    return calls


@pytest.mark.parametrize('command,setup,extra,said', [
    ('sweep', 'sw/sweep.md', ['--out', 'sw'], 'sweep.md already exists'),
    ('sweep', '', ['--out', 'sw', '--jobs', '99'], '--jobs must be 1..16'),
    ('sweep', 'f', ['--out', 'f/sw'], 'is not a directory'),
    ('run', 'f', ['--out', 'f/x/r.mcap'], 'is not a directory'),
    ('run', '', ['--out', 'r.mcap', '--stall-timeout', '-5'], '--stall-timeout must be'),
])
def test_every_cheap_refusal_comes_before_the_probe(hybrid_main, monkeypatch, tmp_path, command,
                                                    setup, extra, said):
    calls = _counting_probe(monkeypatch)
    monkeypatch.chdir(tmp_path)
    if setup:
        (tmp_path / setup).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / setup).write_text('keep')
    args = _loop_args(1024)
    if command == 'sweep':
        args = [a if a != '-T' else '-N' for a in args]
        args[args.index('-N') + 1] = '10,20'
    r = hybrid_main(command, *args, '--cycles', '1', *extra)
    assert r.returncode == 2 and said in r.stderr, r.stderr
    assert r.stderr.count('\n') == 1 and calls == []
    if setup:
        assert (tmp_path / setup).read_text() == 'keep'


def test_a_sweep_probes_each_wall_period_once(monkeypatch):
    from hybrid_tools import capacity
    calls = _counting_probe(monkeypatch)
    measure = capacity.cached_probe()
    runs = [wall_run(1024), wall_run(1024, guard='warn'), wall_run(2048)]
    caps = [check_capacity(r, 'warn', measure=measure) for r in runs]
    assert all(c is not None for c in caps)
    rates = [round(1 / c) for c in calls]         # and the rates that hold, probed again
    assert rates.count(1024) == 1 and rates.count(2048) == 1
    assert len(rates) == len(set(rates))


def test_an_unquoted_off_in_a_run_file_is_off(tmp_path):
    from hybrid_tools.cli import build_parser
    from hybrid_tools.runfile import expand_config
    from hybrid_tools.errors import UsageError
    f = tmp_path / 'c.yaml'
    f.write_text('capacity: off\n')              # YAML 1.1 reads it as false
    argv = expand_config(['run', '--config', str(f)], build_parser())
    assert '--capacity=off' in argv
    f.write_text('capacity: on\n')
    with pytest.raises(UsageError, match='quote it'):
        expand_config(['run', '--config', str(f)], build_parser())


def test_a_sweeps_own_point_file_is_refused_before_the_probe(hybrid_main, monkeypatch,
                                                             tmp_path):
    # provenance: the check looked for n0200.000.mcap, the run writes its own samples per
    # cycle's name (n0199.99999999999997.mcap at M_alpha -1), and it came after the probe
    from compensators import LoopConfig, RunConfig
    from hybrid_tools.campaign import point_path, sweep_runs
    calls = _counting_probe(monkeypatch)
    monkeypatch.chdir(tmp_path)
    base = RunConfig(loop=LoopConfig(mq=-1.0, ma=-1.0, period=2 * math.pi / 100,
                                     compensator='delay'), clock='lockstep', cycles=1.0,
                     fine_steps=2)
    own = point_path('sw/runs', sweep_runs(base, [200.0])[0].loop.samples_per_cycle)
    assert own != point_path('sw/runs', 200.0)
    (tmp_path / 'sw' / 'runs').mkdir(parents=True)
    (tmp_path / own).write_text('keep')
    r = hybrid_main('sweep', '--mq', '-1', '--ma', '-1', '-c', 'delay', '-N', '200', '--clock',
                    'wall', '--time-scale', '20', '--fine-steps', '2', '--cycles', '1',
                    '--out', 'sw')
    assert r.returncode == 2 and 'already exists' in r.stderr, r.stderr
    assert calls == [] and (tmp_path / own).read_text() == 'keep'
