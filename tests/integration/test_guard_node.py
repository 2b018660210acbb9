"""The stability guard as a node: guarded lockstep and wall runs, the stop policy."""


from cases import GUARDED
from compensators import LoopConfig, RunConfig, stability_limit
from compensators.schedule import HELICOPTER
from guardtrace import crossing, run_guard
from hybrid_tools.analysis import analyze, guard_events
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest

COMPENSATORS = GUARDED


def _guarded(tmp_path, name, loop, **kw):
    run = RunConfig(loop=loop, guard='warn', **kw)
    s = run_loop(run, str(tmp_path / name))
    return s, read_recording(s['file'])


@pytest.mark.usefixtures('nodes')
def test_guarded_lockstep_helicopter_is_deterministic_and_matches_the_offline_guard(tmp_path):
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    runs = [_guarded(tmp_path, f'h{i}.mcap', loop, clock='lockstep', cycles=20.0, fine_steps=5)
            for i in range(2)]
    (s, rec), (_, rec2) = runs
    assert s['outcome'] == 'overload'               # the guard warns; it does not intervene
    g = rec.guard
    assert g['j'].size == rec.output['j'].size > 100   # one verdict per sample, all recorded
    for k in g:
        if k != 'log_time':
            assert np.array_equal(g[k], rec2.guard[k]), k
    # the live verdicts are the offline guard's on the same samples
    _, offline = run_guard(loop, g['j'].size)
    assert [int(v) for v in g['level']] == [('OK', 'WARN', 'ALARM').index(r.level)
                                            for r in offline]
    np.testing.assert_allclose(g['margin'], [r.margin for r in offline], rtol=1e-12)
    t_cross = crossing(loop, 40.0, 80.0)
    first_warn = g['t'][np.argmax(g['level'] >= 1)]
    first_alarm = g['t'][np.argmax(g['level'] >= 2)]
    assert first_warn < t_cross <= first_alarm <= t_cross + 2 * loop.period
    # and hybrid analyze reports the same events
    ev = analyze(rec)['guard']
    assert (ev['first_warn_t'], ev['first_alarm_t']) == (first_warn, first_alarm)
    assert ev['stop_t'] is None and ev['fallback_t'] is None
    assert ev['verdicts'] == g['j'].size and sum(ev['levels'].values()) == g['j'].size


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_guarded_wall_run_at_a_safe_rate_raises_nothing(tmp_path):
    base = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    loop = base.with_samples_per_cycle(1.5 * stability_limit(base).samples_per_cycle)
    # time scale 1 (T = 0.3 s of wall time) rides out the machine's stalls of up to 0.2 s
    s, rec = _guarded(tmp_path, 'w.mcap', loop, clock='wall', cycles=2.0, fine_steps=10,
                      time_scale=1.0)
    assert s['outcome'] == 'done'
    assert rec.guard['j'].size == rec.output['j'].size > 20
    assert np.all(rec.guard['level'] == 0), rec.guard['level']
    # realised timing was used: the period is the measured one, not exactly T
    assert np.all(np.abs(rec.guard['period'] / loop.period - 1) < 0.2)


@pytest.mark.usefixtures('nodes')
def test_stop_policy_ends_the_run_cleanly_at_the_first_alarm(tmp_path):
    loop = LoopConfig.make(samples_per_cycle=16, compensator='quadratic', schedule=HELICOPTER)
    run = RunConfig(loop=loop, clock='lockstep', cycles=20.0, fine_steps=5, guard='stop')
    s = run_loop(run, str(tmp_path / 'stop.mcap'))      # verified: the recording is whole
    assert s['outcome'] == 'guard_stop' and 'overload_at' not in s
    rec = read_recording(s['file'])
    g = rec.guard
    alarm = int(np.argmax(g['level'] >= 2))
    assert g['level'][alarm] == 2 and alarm == g['j'].size - 1   # it stops at the first ALARM
    assert rec.output['j'].size == alarm + 1
    ev = analyze(rec)['guard']
    assert ev['first_alarm_t'] == g['t'][alarm]
    assert ev['stop_t'] == pytest.approx(loop.sample_time(alarm + 1), abs=1e-12)


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_stop_policy_in_a_wall_run(tmp_path):
    # unstable from the start (quadratic at 16 samples/cycle on M_Q = -1): the model's ALARM
    # comes with the first sample, and the wall-clock run ends soon after, cleanly
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=16, compensator='quadratic')
    run = RunConfig(loop=loop, clock='wall', cycles=4.0, fine_steps=10, time_scale=4.0,
                    guard='stop')
    s = run_loop(run, str(tmp_path / 'ws.mcap'))
    assert s['outcome'] == 'guard_stop'
    rec = read_recording(s['file'])
    assert rec.guard['level'][0] == 2
    assert guard_events(rec)['stop_t'] < run.t_end / 2     # (too short for analyze's fit)
