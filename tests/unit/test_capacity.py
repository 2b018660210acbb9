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
from hybrid_tools.capacity import (CapacityError, check_capacity, estimate, message_rates,
                                   PROBE_BELOW, REALTIME_SHARE, RECORD_SHARE)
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


def test_shares_are_the_messages_times_half_a_round_plus_the_steps():
    run = wall_run(1024)
    cap = estimate(run, GOOD, CPU, CPU, STEP, cores=2)
    m = message_rates(run)
    # the plant: 2 states, 1 applied, 1 output taken, a block per 10 ms (0.098 per sample)
    assert m['analog_plant'] == pytest.approx(2 + 1 + 1 + (1 / 1024) / 0.01)
    assert m['digital_computer'] == 3
    assert cap.shares['analog_plant'] == pytest.approx(1024 * (m['analog_plant'] * CPU / 2
                                                               + 2 * STEP))
    assert cap.shares['digital_computer'] == pytest.approx(1024 * 3 * CPU / 2)
    assert 'stability_guard' not in cap.shares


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
    assert sum(cap.shares.values()) > RECORD_SHARE * 2
    rt = [v for k, v in cap.shares.items() if k != 'hybrid_recorder']
    assert max(rt) <= REALTIME_SHARE and 'recorder' in cap.warn[0]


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
    assert calls == [pytest.approx(1 / 4096)] * 2
    # time-scaled: the wall period decides, not the problem period
    scaled = RunConfig(loop=wall_run(100).loop, clock='wall', cycles=2.0, fine_steps=2,
                       time_scale=100.0 / 4096)
    assert check_capacity(scaled, 'warn', measure=measure) is None    # 0.41 s per sample
    fast = RunConfig(loop=wall_run(100).loop, clock='wall', cycles=2.0, fine_steps=2,
                     time_scale=40.96)
    assert check_capacity(fast, 'warn', measure=measure).period == pytest.approx(1 / 4096)
    with pytest.raises(CapacityError, match='--capacity must be'):
        check_capacity(wall_run(4096), 'maybe', measure=measure)
