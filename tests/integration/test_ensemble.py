"""
Ensembles of perturbed RTHS benchmark plants (issue 25): here and on a Dask cluster.

Every (plant, compensator) is a real lockstep run; its criteria must equal those of the
reference simulation of the same perturbed loop (``simulate`` and ``loop_criteria``, to
1e-9 relative), the statistics must be those of the points' criteria (numpy's mean, sample
standard deviation and maximum), the hypercube's points must be stratified within their ranges,
and a cluster's ensemble must give the same statistics and recordings under the same names.
"""

import json
import subprocess
import sys

from compensators.criteria import loop_criteria
from compensators.runconfig import RunConfig
from compensators.sim import simulate
from hybrid_tools.recording import read_recording
import numpy as np
from paths import REPO
import pytest

pytestmark = pytest.mark.usefixtures('nodes')

ENSEMBLE = ('ensemble', '--plant', 'rths-benchmark', '--period', '0.0009765625',
            '--excite', 'synthetic:seed=2,pga=0.25,duration=2', '--problem-time', '2.5',
            '--fine-steps', '2', '--points', '2', '--seed', '7',
            '--compensators', 'delay;ats', '--jobs', '2')


def hybrid(*args, timeout=600):
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def test_an_ensemble_here_equals_the_reference_and_its_statistics(tmp_path):
    out = tmp_path / 'ens'
    p = hybrid(*ENSEMBLE, '--out', str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads((out / 'ensemble.json').read_text())
    assert [x['name'] for x in d['perturbations']] == ['ke', 'beta1', 'beta2', 'a3']
    pts = np.array([[pt[x['name']] for x in d['perturbations']] for pt in d['points']])
    lo = np.array([x['lo'] for x in d['perturbations']])
    hi = np.array([x['hi'] for x in d['perturbations']])
    assert np.all(pts >= lo) and np.all(pts <= hi)
    # Latin: the two points fall in different halves of every range
    halves = np.floor((pts - lo) / (hi - lo) * 2)
    assert all(sorted(h) == [0, 1] for h in halves.T)
    files = [r['file'] for r in d['runs']]
    assert len(set(files)) == 4
    for r in d['runs']:
        rec = read_recording(r['file'])
        run = rec.config
        assert dict(run.loop.plant_params) == pytest.approx(d['points'][r['point']])
        assert run.loop.compensator.spec == r['compensator']
        ref = simulate(run.loop, rec.output['j'].size)
        want = loop_criteria(run.loop, ref.t, ref.x, ref.m, ref.law_states)
        for k in ('J1', 'J2', 'J3', 'J4', 'J5', 'J6', 'J7', 'J8', 'J9'):
            assert r['criteria'][k] == pytest.approx(want[k], rel=1e-9, abs=1e-12), k
    for comp in ('delay', 'ats'):
        j2 = np.array([r['criteria']['J2'] for r in d['runs'] if r['compensator'] == comp])
        st = d['stats'][comp]['J2']
        assert st['mean'] == pytest.approx(j2.mean(), rel=1e-12)
        assert st['std'] == pytest.approx(j2.std(ddof=1), rel=1e-12)
        assert st['max'] == pytest.approx(j2.max(), rel=1e-12)
    assert d['stats']['ats']['J2']['mean'] < d['stats']['delay']['J2']['mean']
    assert '| ats | 2 |' in (out / 'ensemble.md').read_text()
    # the same command again: the results exist and are not overwritten
    q = hybrid(*ENSEMBLE, '--out', str(out))
    assert q.returncode == 2 and 'exists' in q.stderr and 'Traceback' not in q.stderr


def test_an_ensemble_on_a_dask_cluster_gives_the_same_statistics(tmp_path, dask_cluster):
    p = hybrid(*ENSEMBLE, '--scheduler', dask_cluster, '--out', str(tmp_path / 'remote'))
    assert p.returncode == 0, p.stderr
    q = hybrid(*ENSEMBLE, '--out', str(tmp_path / 'local'))
    assert q.returncode == 0, q.stderr
    rd = json.loads((tmp_path / 'remote' / 'ensemble.json').read_text())
    ld = json.loads((tmp_path / 'local' / 'ensemble.json').read_text())
    assert rd['stats'] == ld['stats'] and rd['points'] == ld['points']
    for a, b in zip(rd['runs'], ld['runs']):
        assert a['file'].replace('remote', 'local') == b['file']
        ra, rb = read_recording(a['file']), read_recording(b['file'])
        assert np.array_equal(ra.output['y'], rb.output['y'])
    assert RunConfig.from_dict(rd['config']) == RunConfig.from_dict(ld['config'])
