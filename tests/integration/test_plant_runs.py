"""Other plants in real runs: each preset equals the reference, the guard falls back."""


from compensators.loopconfig import LoopConfig
from compensators.plant import PRESETS
from compensators.sim import simulate
import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures('nodes')

PLANTS = tuple(PRESETS)
ZOH_COMPENSATORS = ('delay', 'linear', 'quadratic', 'munroe:taps=4,degree=2', 'input',
                    'miura-iwata', 'corrected', 'coeffs:1.3,-0.2,-0.1')


@pytest.mark.parametrize('plant,comp,tau', [
    ('sdof-actuator', 'linear', 1.0), ('sdof-actuator', 'miura-iwata', 0.6),
    ('two-storey', 'quadratic', 1.0), ('two-storey', 'input', 1.4),
    ('motor-load', 'foh', 0.5), ('motor-load', 'corrected', 1.0)])
def test_lockstep_run_of_each_preset_equals_the_reference(tmp_path, plant, comp, tau):
    from compensators.runconfig import RunConfig
    from hybrid_tools.analysis import analyze
    from hybrid_tools.launch import run_loop
    from hybrid_tools.recording import read_recording
    loop = LoopConfig.make(plant=plant, samples_per_cycle=40, tau_over_t=tau, compensator=comp)
    run = RunConfig(loop=loop, cycles=2.0, fine_steps=8)
    s = run_loop(run, str(tmp_path / 'p.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    assert rec.config == run
    out = rec.output
    nj = out['j'].size
    np.testing.assert_array_equal(out['j'], np.arange(nj))
    ref = simulate(loop, nj)
    cols = [out[k] for k in loop.model.states] + [out['m'], out['y']]
    for ours, theirs in zip(cols, list(ref.x.T) + [ref.m, ref.y]):
        scale = max(float(np.max(np.abs(theirs))), 1e-300)
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * scale
    # every fine-step state is recorded, with the plant's named states
    assert rec.state['t'].size == (nj - 1) * 8 + 1
    res = analyze(rec)
    assert res['verdict'] in ('stable', 'UNSTABLE') and not res['mismatch']
    assert res['dominant']['relative'] < 1e-6
    assert set(res['error']) >= {f'rms_{k}' for k in loop.model.states}


def test_guarded_lockstep_run_of_another_plant_falls_back_like_the_offline_guard(tmp_path):
    # two-storey at 30 samples per cycle: linear prediction is unstable (limit 34.6), the
    # guard's model says so at once and fallback:auto picks the law with the largest margin
    from compensators.runconfig import RunConfig
    from compensators.guard import simulate_guarded
    from hybrid_tools.analysis import analyze
    from hybrid_tools.launch import run_loop
    from hybrid_tools.recording import read_recording
    loop = LoopConfig.make(plant='two-storey', samples_per_cycle=30, compensator='linear')
    run = RunConfig(loop=loop, cycles=4.0, fine_steps=4, guard='fallback:auto')
    ref, reports = simulate_guarded(run)
    assert ref.switches and reports[0].level == 'ALARM'
    s = run_loop(run, str(tmp_path / 'g.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    out = rec.output
    n = out['j'].size
    assert n == ref.t.size
    for ours, theirs in zip([out[k] for k in loop.model.states] + [out['y']],
                            list(ref.x.T) + [ref.y]):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * np.max(np.abs(theirs))
    res = analyze(rec)
    assert res['switches'][0]['to'] == run.compensators[ref.switches[0][2]].spec
    assert res['switches'][0]['mq'] is None and res['verdict'] == 'stable'
