"""
Measured sweeps on a Dask cluster (``hybrid sweep --scheduler``): the same table as here.

A real ``distributed.LocalCluster`` with two worker processes (each point's loop processes run
on a ROS domain of their own, started by the worker); lockstep runs are deterministic, so the
table and the recorded samples must be identical to the local sweep's, and a point that fails
on a worker is reported failed while the others complete.
"""

import json
import os
import socket
import subprocess
import sys

from hybrid_tools.recording import read_recording
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEP = ('sweep', '--mq', '-1', '-c', 'linear', '--cycles', '1.5', '--fine-steps', '4')


def hybrid(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


@pytest.fixture(scope='module')
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c.scheduler_address


def _table(out):
    d = json.loads((out / 'sweep.json').read_text())
    keep = ('n', 'outcome', 'stable', 'verdict', 'identified_radius', 'analytic_radius', 'error')
    return [{k: r.get(k) for k in keep} for r in d['results']], d


def test_a_sweep_on_a_dask_cluster_gives_the_local_table(tmp_path, cluster):
    grid = ('--samples-per-cycle', '12,14,16')
    p = hybrid(*SWEEP, *grid, '--scheduler', cluster, '--out', str(tmp_path / 'remote'))
    assert p.returncode == 0, p.stderr
    q = hybrid(*SWEEP, *grid, '--out', str(tmp_path / 'local'))
    assert q.returncode == 0, q.stderr
    remote, rd = _table(tmp_path / 'remote')
    local, ld = _table(tmp_path / 'local')
    assert remote == local
    assert rd['measured_limit'] == ld['measured_limit'] and rd['measured_limit'] is not None
    for r, loc in zip(rd['results'], ld['results']):
        assert r['worker'] and os.path.dirname(r['file']) == str(tmp_path / 'remote' / 'runs')
        a, b = read_recording(r['file']), read_recording(loc['file'])
        for key in ('j', 'y', 'm', 'Q', 'alpha'):
            assert np.array_equal(a.output[key], b.output[key])
        assert np.array_equal(a.state['alpha'], b.state['alpha'])


def test_a_failed_point_on_a_worker_is_reported_and_the_sweep_goes_on(tmp_path, cluster):
    # at 3 samples per cycle a 1.5-cycle run has 5 samples: too few to analyse
    out = tmp_path / 'mixed'
    p = hybrid(*SWEEP, '--samples-per-cycle', '3,14', '--scheduler', cluster, '--out', str(out))
    assert p.returncode == 1 and '1 run(s) of the sweep failed' in p.stderr
    table, _ = _table(out)
    assert 'at least 8 are needed' in table[0]['error'] and table[0]['stable'] is None
    assert table[1]['error'] is None and table[1]['verdict'] == 'stable'


def test_a_bad_scheduler_is_one_line(tmp_path):
    p = hybrid(*SWEEP, '--samples-per-cycle', '12', '--scheduler', 'nowhere',
               '--out', str(tmp_path / 'x'))
    assert p.returncode == 2 and 'tcp://HOST:PORT' in p.stderr
    with socket.socket() as s:               # a port of this host nothing listens on
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    p = hybrid(*SWEEP, '--samples-per-cycle', '12', '--scheduler', f'tcp://127.0.0.1:{port}',
               '--out', str(tmp_path / 'y'), timeout=120)
    assert p.returncode == 1 and 'cannot reach the Dask scheduler' in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) <= 2
