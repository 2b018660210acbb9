"""
Measured sweeps on a Dask cluster (``hybrid sweep --scheduler``): the same table as here.

A real ``distributed.LocalCluster`` with two worker processes (each point's loop processes run
on a ROS domain of their own, started by the worker); lockstep runs are deterministic, so the
table and the recorded samples must be identical to the local sweep's, and a point that fails
on a worker is reported failed while the others complete.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time

from hybrid_tools.recording import read_recording
import numpy as np
from paths import REPO
import pytest

pytestmark = pytest.mark.usefixtures('nodes')

SWEEP = ('sweep', '--mq', '-1', '-c', 'linear', '--cycles', '1.5', '--fine-steps', '4')


def hybrid(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def _table(out):
    d = json.loads((out / 'sweep.json').read_text())
    keep = ('n', 'outcome', 'stable', 'verdict', 'identified_radius', 'analytic_radius', 'error')
    return [{k: r.get(k) for k in keep} for r in d['results']], d


def test_a_sweep_on_a_dask_cluster_gives_the_local_table(tmp_path, dask_cluster):
    grid = ('--samples-per-cycle', '12,14,16')
    p = hybrid(*SWEEP, *grid, '--scheduler', dask_cluster, '--out', str(tmp_path / 'remote'))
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


def test_a_failed_point_on_a_worker_is_reported_and_the_sweep_goes_on(tmp_path, dask_cluster):
    # at 3 samples per cycle a 1.5-cycle run has 5 samples: too few to analyse
    out = tmp_path / 'mixed'
    p = hybrid(*SWEEP, '--samples-per-cycle', '3,14', '--scheduler', dask_cluster,
               '--out', str(out))
    assert p.returncode == 1, p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert '1 run(s) of the sweep failed: ' in last and 'at least 8 are needed' in last, last
    assert 'run failed: ' in (out / 'sweep.md').read_text()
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


def _wait_for_line(path, needle, procs, deadline=180.0):
    """Wait until the log at ``path`` holds ``needle``; every process of ``procs`` still up."""
    end = time.monotonic() + deadline
    while True:
        text = path.read_text(errors='replace') if path.exists() else ''
        if needle in text:
            return
        dead = {name: p.returncode for name, p in procs.items() if p.poll() is not None}
        assert not dead, (dead, text[-2000:])
        assert time.monotonic() < end, (needle, text[-2000:])
        time.sleep(0.2)


def _stop(procs):
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs.values():
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.mark.usefixtures('netns_root')
def test_the_readme_cluster_on_hosts_of_their_own(tmp_path):
    # the README's recipe as a user takes it: scripts/hybrid-scheduler on one host,
    # scripts/hybrid-worker on two more, `scripts/hybrid sweep --scheduler` from a fourth; each
    # host a network namespace (198.18.241.0/24), nothing of the project's environment given to
    # any of them but what the scripts set up (a scheduler that cannot import the project fails
    # every point: Dask unpickles the task graph there too)
    from hybrid_tools.netns import Netns, our_namespaces
    env = {'PATH': '/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin',
           'HOME': os.environ.get('HOME', '/root'), 'LANG': 'C.UTF-8'}
    scripts = os.path.join(REPO, 'scripts')
    grid = ('--samples-per-cycle', '12,14,16')
    procs = {}
    with Netns(241, ['sched', 'worka', 'workb', 'client']) as net:
        try:
            addr = f'tcp://{net.address("sched")}:8786'
            logs = {name: tmp_path / f'{name}.log' for name in ('sched', 'worka', 'workb')}

            def start(name, *cmd):
                with open(logs[name], 'w') as fh:
                    procs[name] = subprocess.Popen(net.prefix(name) + list(cmd), cwd=tmp_path,
                                                   env=env, stdout=fh, stderr=subprocess.STDOUT,
                                                   start_new_session=True)
            start('sched', os.path.join(scripts, 'hybrid-scheduler'), '--host',
                  net.address('sched'), '--no-dashboard')
            _wait_for_line(logs['sched'], 'Scheduler at:', procs)
            for w in ('worka', 'workb'):
                start(w, os.path.join(scripts, 'hybrid-worker'), addr, '--no-dashboard')
            for w in ('worka', 'workb'):
                _wait_for_line(logs[w], 'Registered to', procs)
            remote = tmp_path / 'remote'
            p = subprocess.run(net.prefix('client') + [
                os.path.join(scripts, 'hybrid'), *SWEEP, *grid, '--scheduler', addr,
                '--out', str(remote)], capture_output=True, text=True, timeout=600, env=env,
                cwd=tmp_path)
            assert p.returncode == 0, (p.stdout, p.stderr,
                                       {n: f.read_text()[-3000:] for n, f in logs.items()})
        finally:
            _stop(procs)
    assert not [n for n, pid in our_namespaces() if pid == os.getpid()]
    q = hybrid(*SWEEP, *grid, '--out', str(tmp_path / 'local'))
    assert q.returncode == 0, q.stderr
    rows, rd = _table(remote)
    local, ld = _table(tmp_path / 'local')
    assert rows == local
    assert rd['measured_limit'] == ld['measured_limit'] and rd['measured_limit'] is not None
    # every point ran on a worker, and its recording equals the local one
    assert all(r['worker'] for r in rd['results'])
    for r, loc in zip(rd['results'], ld['results']):
        a, b = read_recording(r['file']), read_recording(loc['file'])
        for key in ('j', 'y', 'm', 'Q', 'alpha'):
            assert np.array_equal(a.output[key], b.output[key])
        assert np.array_equal(a.state['alpha'], b.state['alpha'])


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_kept_recordings_exist_and_a_lost_worker_is_named(tmp_path):
    # the scripts' cluster on this host: --no-fetch leaves each recording on the worker at the
    # path the table gives (it named a folder already removed); then the only worker dies in
    # the middle of a point (scheduler and worker started as the README says)
    scripts = os.path.join(REPO, 'scripts')
    kept = tmp_path / 'kept'
    env = dict(os.environ, HYBRID_CLUSTER_RUNS=str(kept))
    port = _free_port()
    addr = f'tcp://127.0.0.1:{port}'
    logs = {n: tmp_path / f'{n}.log' for n in ('sched', 'worker')}
    procs = {}

    def start(name, *cmd):
        with open(logs[name], 'w') as fh:
            procs[name] = subprocess.Popen(list(cmd), cwd=tmp_path, env=env, stdout=fh,
                                           stderr=subprocess.STDOUT, start_new_session=True)
    try:
        start('sched', os.path.join(scripts, 'hybrid-scheduler'), '--host', '127.0.0.1',
              '--port', str(port), '--no-dashboard')
        _wait_for_line(logs['sched'], 'Scheduler at:', procs)
        start('worker', os.path.join(scripts, 'hybrid-worker'), addr, '--no-dashboard')
        _wait_for_line(logs['worker'], 'Registered to', procs)
        p = hybrid(*SWEEP, '--samples-per-cycle', '12,14', '--scheduler', addr, '--no-fetch',
                   '--out', str(tmp_path / 'nf'))
        assert p.returncode == 0, p.stderr
        d = json.loads((tmp_path / 'nf' / 'sweep.json').read_text())
        for r in d['results']:
            host, _, path = r['file'].partition(':')
            assert host == socket.gethostname() and path.startswith(str(kept)), r['file']
            assert read_recording(path).counts['/plant/state'] > 0         # kept means kept
        assert not list((tmp_path / 'nf' / 'runs').glob('*.mcap'))         # not fetched
        # now a long point, and its worker (nanny and all) killed once it is running
        long = subprocess.Popen(
            [sys.executable, '-m', 'hybrid_tools', 'sweep', '--mq', '-1', '-c', 'linear',
             '--cycles', '400', '--fine-steps', '20', '--samples-per-cycle', '20',
             '--scheduler', addr, '--no-fetch', '--out', str(tmp_path / 'lost')],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while not list(kept.glob('lost-*/*.partial')):          # the point's recording
            assert long.poll() is None and time.monotonic() < deadline, long.communicate()
            time.sleep(0.2)
        os.killpg(procs['worker'].pid, signal.SIGKILL)
        procs['worker'].wait()
        out, err = long.communicate(timeout=180)
        assert long.returncode == 1, (out, err)
        last = err.strip().splitlines()[-1]
        assert '1 run(s) of the sweep failed' in last and 'no worker for' in last, last
    finally:
        _stop(procs)
