"""
Excited runs with real nodes (issue 25): each excitation kind equals the reference.

A lockstep run's samples must equal the reference simulation (``simulate``: the same plant
and computer objects composed in one process) to 1e-9 relative; the recording's
``/excitation`` must hold every sample's g, equal to the configured signal; the analysis must
find the analytic roots from the free response (the samples less the exact forced response)
and no mismatch.  The wall run checks the path a user takes with a record file and the
signal's values at the instants the computer sampled.
"""

from lockstep import assert_equals_reference
import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures('nodes')


def _record(tmp_path):
    f = tmp_path / 'motion.csv'
    t = np.arange(0, 1.5, 0.01)
    a = np.sin(2 * np.pi * 2.0 * t) * np.exp(-t)
    rows = ''.join(f'{float(u)!r},{float(v)!r}\n' for u, v in zip(t, a))
    f.write_text('time_s,accel_m_s2\n' + rows)
    return f


@pytest.mark.parametrize('excite', ['chirp:f0=0.5,f1=6,duration=1.0,amp=3',
                                    'sine:f=2,amp=1',
                                    'synthetic:seed=11,pga=0.2,duration=1.2',
                                    'record'])
def test_lockstep_excited_run_equals_the_reference(tmp_path, excite):
    from compensators.loopconfig import LoopConfig
    from compensators.runconfig import RunConfig
    from compensators.sim import simulate
    from hybrid_common import topics as tp
    from hybrid_tools.analysis import analyze
    from hybrid_tools.launch import run_loop
    from hybrid_tools.recording import read_recording
    if excite == 'record':
        excite = f'record:{_record(tmp_path)},scale=2'
    loop = LoopConfig.make(plant='sdof-actuator', samples_per_cycle=40, compensator='linear',
                           excitation=excite)
    run = RunConfig(loop=loop, cycles=4.0, fine_steps=6)
    s = run_loop(run, str(tmp_path / 'e.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    assert rec.config == run and rec.config.loop.excitation == loop.excitation
    out = rec.output
    nj = out['j'].size
    ref = assert_equals_reference(out, loop)
    free = simulate(loop.replace(excitation=None), nj)
    assert np.max(np.abs(ref.x[:, 0] - free.x[:, 0])) > 1e-2 * np.max(np.abs(free.x[:, 0]))
    ex = rec.excitation
    assert rec.counts[tp.EXCITATION] == nj
    np.testing.assert_array_equal(ex['j'], np.arange(nj))
    g = loop.excitation_at(ex['t'])
    assert np.max(np.abs(ex['g'] - g)) <= 1e-12 * np.max(np.abs(g))
    res = analyze(rec)
    assert not res['mismatch'] and not res['incomplete'], res
    assert res['excitation']['identified_from'].startswith('free response')
    assert res['dominant']['relative'] < 1e-6
    assert res['error']['rms_x'] > 0


@pytest.mark.usefixtures('wall_clock')
def test_wall_run_with_a_record_samples_the_signal_where_it_sampled(tmp_path, cli):
    from hybrid_tools.recording import read_recording
    f = _record(tmp_path)
    out = tmp_path / 'w.mcap'
    p = cli('run', '--plant', 'sdof-actuator', '-N', '40', '-c', 'linear', '--clock', 'wall',
            '--cycles', '3', '--fine-steps', '4', '--excite', f'record:{f}', '--out', str(out),
            timeout=180)
    assert p.returncode == 0, p.stderr
    rec = read_recording(str(out))
    ex, o = rec.excitation, rec.output
    assert ex['j'].size == o['j'].size > 0
    np.testing.assert_array_equal(ex['t'], o['t_sample'])
    g = rec.config.loop.excitation_at(ex['t'])
    assert np.max(np.abs(ex['g'] - g)) <= 1e-12 * np.max(np.abs(g))
    p = cli('analyze', str(out))
    assert p.returncode == 0 and 'excitation: record:motion.csv' in p.stdout, p.stdout


def test_rths_benchmark_scenario_end_to_end(cli, tmp_path):
    import json
    import os
    out = tmp_path / 'sc'
    p = cli('scenario', 'rths-benchmark', '--out', str(out), '--json', timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    summary = json.loads(p.stdout)
    runs = {r['label']: r for r in summary['runs']}
    assert len(runs) == 6
    for r in runs.values():
        assert r['reference_max_relative'] <= 1e-9, r
        assert all(r['criteria'][k] is not None for k in r['criteria']), r
    for exc in ('chirp', 'ground motion'):
        none, lin, ats = (runs[f'{exc}, {c}'] for c in ('delay', 'linear', 'ats'))
        # the uncompensated runs grow past the specimen's 50 mm limit (issue 32, item 5)
        assert none['outcome'] == 'overload' and ats['outcome'] == 'done'
        # the actuator's ~24 ms lag destabilises the first mode unless it is compensated
        assert none['verdict'] == lin['verdict'] == 'UNSTABLE' and ats['verdict'] == 'stable'
        assert none['criteria']['J1'] > 20.0 and ats['criteria']['J1'] < 2.0
        assert ats['criteria']['J2'] < 0.2 * lin['criteria']['J2']
        assert ats['criteria']['J4'] < 20.0
    assert os.path.getsize(summary['figure']) > 20_000
