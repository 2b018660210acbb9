"""The fallback in real runs: the helicopter scenario end to end and a wall-clock switch."""

import json
import os

from compensators import LoopConfig, RunConfig
from compensators.guard import simulate_guarded
from hybrid_tools.analysis import analyze
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest


@pytest.mark.usefixtures('nodes')
def test_helicopter_scenario_end_to_end(cli, tmp_path):
    out = tmp_path / 'sc'
    p = cli('scenario', 'helicopter', '--out', str(out), '--json', timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    summary = json.loads(p.stdout)
    plain, warn, fb = summary['runs']
    assert plain['outcome'] == warn['outcome'] == 'overload'
    assert fb['outcome'] == 'done' and fb['verdict'] == 'stable'
    assert warn['warn_lead_cycles'] > warn['alarm_lead_cycles'] > 5
    assert fb['fallback_to'] == 'linear' and fb['fallback_t'] > fb['first_alarm_t']
    for r in summary['runs']:                      # each run is the reference simulation's
        assert r['reference_max_relative'] <= 1e-9, r
    assert os.path.getsize(summary['figure']) > 10_000
    # the fallback run's recording: the switch is recorded where the reference makes it
    rec = read_recording(fb['file'])
    run = rec.config
    tr, _ = simulate_guarded(run)
    (j, _, b), = tr.switches
    laws = rec.output['compensator'][np.argsort(rec.output['j'])]
    assert np.all(laws[:j] == 0) and np.all(laws[j:] == b)
    sw = [s for s in rec.status if s.get('state') == 'switch']
    assert [(s['j'], s['to_compensator']) for s in sw] == [(j, run.compensators[b].spec)]
    res = analyze(rec)
    assert res['mismatch'] == [] and res['guard']['fallback_t'] == fb['fallback_t']
    # the guard's live identification agrees with hybrid analyze's windows
    g = rec.guard
    live = dict(zip(g['j'].astype(int), g['identified_radius']))
    win = res['windows']
    pairs = [(live[j], r) for j, r, e in zip(win['j'], win['identified_radius'], win['residual'])
             if r is not None and e is not None and e < 1e-9 and live.get(j, -1) > 0]
    # the guard fits no window in which the gains, the delay or the law changed (it judges by
    # the model there): 72 windows of this story's fixed stretches are fitted live
    assert len(pairs) > 60
    a, b2 = np.array(pairs).T
    np.testing.assert_allclose(a, b2, rtol=1e-6)
    # an existing output is never replaced without --force
    again = cli('scenario', 'helicopter', '--out', str(out), timeout=60)
    assert again.returncode == 2 and 'exists' in again.stderr
    assert read_recording(fb['file']).output['j'].size == rec.output['j'].size


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_fallback_in_a_wall_run(tmp_path):
    # quadratic on M_Q = -1 at 16 samples/cycle is unstable from the start: the model's ALARM
    # comes with the first verdict, and the computer switches while the run goes on
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=16, compensator='quadratic')
    run = RunConfig(loop=loop, clock='wall', cycles=3.0, fine_steps=10, time_scale=1.0,
                    guard='fallback:auto')
    s = run_loop(run, str(tmp_path / 'wf.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    res = analyze(rec)
    assert res['mismatch'] == [], res['mismatch']
    (sw,) = res['switches']
    assert sw['from'] == 'quadratic' and sw['j'] <= 4
    assert res['guard']['first_alarm_t'] < sw['t']
    # after the switch the loop is stable: the last verdicts are at most WARN
    assert np.all(rec.guard['level'][-10:] < 2)
    assert np.max(np.abs(rec.output['alpha'])) < 10.0
