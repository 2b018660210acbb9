"""
Reused loop processes (:class:`hybrid_tools.pool.LoopPool`): the fresh run's recording exactly.

Lockstep runs are deterministic, so every recorded value (every field of every plant state,
output and applied message; only the wall receipt times differ) of a run on reused processes
must equal the same run on fresh processes, whatever ran on the pool before: another
configuration, another plant, an overload, a run whose computer was killed or stopped.  A run
that did not end the normal way replaces the pool's processes; one that did keeps them.
"""

import os
import signal
import subprocess
import sys

from compensators import LoopConfig, RunConfig
from hybrid_tools.errors import RunFailed
from hybrid_tools.launch import run_loop
from hybrid_tools.pool import LoopPool
from hybrid_tools.recording import read_recording
import numpy as np
from paths import REPO
import pytest

pytestmark = pytest.mark.usefixtures('nodes')


def make(comp='linear', n=20.0, cycles=2.0, fine=10, **kw):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n, compensator=comp)
    return RunConfig(loop=loop, clock='lockstep', cycles=cycles, fine_steps=fine, **kw)


def assert_same_recording(a_path, b_path):
    a, b = read_recording(a_path), read_recording(b_path)
    assert a.counts == b.counts
    for topic in ('state', 'output', 'applied'):
        ca, cb = getattr(a, topic), getattr(b, topic)
        keys = sorted(k for k in ca if k != 'log_time')
        assert keys == sorted(k for k in cb if k != 'log_time')
        for k in keys:
            assert ca[k].size and np.array_equal(ca[k], cb[k]), (topic, k)
    assert a.config == b.config


def pids(pool):
    return {name: p.pid for name, p in pool.servers.items()}


@pytest.fixture(scope='module')
def fresh(tmp_path_factory):
    """Record on fresh processes the runs the pooled ones are compared with (once)."""
    d = tmp_path_factory.mktemp('fresh')
    runs = {'linear': make(), 'delay': make('delay', n=12.0),
            'two-storey': RunConfig(loop=LoopConfig.make(plant='two-storey', compensator='input',
                                                         samples_per_cycle=40.0),
                                    clock='lockstep', cycles=1.0, fine_steps=5),
            'overload': make('delay', n=6.0, cycles=8.0, overload=3.0)}
    out = {}
    for name, run in runs.items():
        path = str(d / f'{name}.mcap')
        s = run_loop(run, path)
        out[name] = (run, path, s['outcome'])
    assert out['overload'][2] == 'overload' and out['linear'][2] == 'done'
    return out


def test_runs_on_reused_processes_equal_fresh_runs(fresh, tmp_path):
    with LoopPool() as pool:
        seen = None
        for k, name in enumerate(('linear', 'delay', 'two-storey', 'overload', 'linear')):
            run, ref, outcome = fresh[name]
            path = str(tmp_path / f'{k}-{name}.mcap')
            s = run_loop(run, path, pool=pool)
            assert s['outcome'] == outcome and s['domain'] == pool.domain
            assert_same_recording(path, ref)
            if seen is None:
                seen = pids(pool)
            assert pids(pool) == seen          # the same processes took every run
        assert pool.runs == 5 and pool.replaced == 0


@pytest.mark.parametrize('how', ['killed', 'stopped'])
def test_a_run_that_goes_wrong_does_not_poison_the_next(fresh, tmp_path, how):
    run, ref, _ = fresh['linear']
    with LoopPool() as pool:
        run_loop(run, str(tmp_path / 'first.mcap'), pool=pool)
        before = pids(pool)

        def hurt(procs):
            sig = signal.SIGKILL if how == 'killed' else signal.SIGSTOP
            os.kill(procs['digital_computer'].pid, sig)
        with pytest.raises(RunFailed) as e:
            run_loop(make(cycles=20.0), str(tmp_path / 'bad.mcap'), pool=pool, on_start=hurt,
                     stall_timeout=3.0)
        assert 'digital_computer' in str(e.value)
        assert pool.replaced == 1 and not pool.servers, pool.why_replaced   # every one anew
        path = str(tmp_path / 'after.mcap')
        assert run_loop(run, path, pool=pool)['outcome'] == 'done'
        assert_same_recording(path, ref)
        assert set(pids(pool).values()).isdisjoint(before.values())


def test_a_sweep_on_reused_processes_equals_one_on_fresh_ones(tmp_path):
    from hybrid_tools.campaign import run_sweep
    base = make(cycles=1.5, fine=4)
    grid = [3.0, 12.0, 14.0, 16.0]       # 3: five samples, too few to analyse: a failed point
    a, _ = run_sweep(base, grid, str(tmp_path / 'reused'), jobs=2, progress=False)
    b, _ = run_sweep(base, grid, str(tmp_path / 'fresh'), jobs=2, progress=False, reuse=False)
    keep = ('n', 'outcome', 'stable', 'verdict', 'identified_radius', 'analytic_radius')
    assert [{k: r.get(k) for k in keep} for r in a] == [{k: r.get(k) for k in keep} for r in b]
    assert 'at least 8 are needed' in a[0]['error'] and 'error' not in a[1]
    for ra, rb in zip(a[1:], b[1:]):
        assert_same_recording(ra['file'], rb['file'])


@pytest.mark.parametrize('args, why', [([], 'usage'), (['no_such_module_x'], 'cannot load'),
                                       (['-h'], 'usage')])
def test_serve_bad_use_is_one_line(args, why):
    p = subprocess.run([sys.executable, '-m', 'hybrid_common.serve', *args], capture_output=True,
                       text=True, timeout=60, cwd=REPO, stdin=subprocess.DEVNULL)
    assert p.returncode == 2 and why in p.stderr and 'Traceback' not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_serve_ends_at_the_end_of_input_and_ignores_a_bad_line(tmp_path):
    p = subprocess.run([sys.executable, '-m', 'hybrid_common.serve',
                        'digital_node.digital_computer'], input='not json\n{"stop": true}\n',
                       capture_output=True, text=True, timeout=60, cwd=REPO)
    assert p.returncode == 0 and 'not a request' in p.stderr


@pytest.mark.usefixtures('wall_clock')
def test_a_wall_run_leaves_no_real_time_thread_for_the_lockstep_run_after(fresh, tmp_path):
    # a wall-clock run makes the plant's and computer's threads real-time; the lockstep run
    # that follows on the same processes must find them ordinary again (its loop never sleeps)
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=10.0, compensator='linear')
    wall = RunConfig(loop=loop, clock='wall', cycles=1.0, fine_steps=5, time_scale=20.0)
    run, ref, _ = fresh['linear']
    with LoopPool() as pool:
        run_loop(wall, str(tmp_path / 'wall.mcap'), pool=pool, verify=False)
        assert pool.replaced == 0
        for name, p in pool.servers.items():
            for tid in os.listdir(f'/proc/{p.pid}/task'):
                assert os.sched_getscheduler(int(tid)) == os.SCHED_OTHER, (name, tid)
        path = str(tmp_path / 'after.mcap')
        run_loop(run, path, pool=pool)
        assert_same_recording(path, ref)


def test_run_slots_bound_the_runs_and_free_a_pool_when_its_processes_are_done(monkeypatch):
    # the sweep's slots (no processes: a stand-in pool): at most `jobs` runs hold a slot at
    # once, a pool's on_free gives its slot back before the run's caller has finished, and
    # the freed pool is the one the next run gets
    import threading
    from hybrid_tools import campaign

    class StandIn:
        made = 0

        def __init__(self):
            StandIn.made += 1
            self.on_free = None

        def close(self):
            pass
    monkeypatch.setattr(campaign, 'LoopPool', StandIn)
    slots = campaign._Slots(2, reuse=True)
    run = make()
    a, b = slots.take(run), slots.take(run)
    pa, pb = a.__enter__(), b.__enter__()
    assert pa is not pb and StandIn.made == 2
    # the context managers are kept: a dropped one gives its slot back when collected
    third, held = [], []

    def enter():
        held.append(slots.take(run))
        third.append(held[-1].__enter__())
    t = threading.Thread(target=enter)
    t.start()
    t.join(0.3)
    assert t.is_alive() and not third             # both slots held: the third run waits
    pa.on_free()                                  # a's processes are done with its run
    t.join(5.0)
    assert third == [pa] and StandIn.made == 2    # the third run got a's pool at once
    a.__exit__(None, None, None)                  # a's caller finishes later: no second release
    d = threading.Thread(target=enter)
    d.start()
    d.join(0.3)
    assert d.is_alive()                           # still two slots held (b, the third run)
    b.__exit__(None, None, None)
    d.join(5.0)
    assert third[1] is pb and StandIn.made == 2
    fresh = campaign._Slots(1, reuse=False).take(run)
    assert fresh.__enter__() is None
    fresh.__exit__(None, None, None)
