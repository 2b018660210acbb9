"""
The recorder closes its file as soon as it holds the whole run, and nothing after that is lost.

It closes once every loop topic holds what the final statuses say was sent, plus a 20 ms
margin, after taking whatever its readers still hold.  The messages the statuses do not count
are each node's last diagnostics, published just before its final status: every one of them
must be in the file, on fresh processes and on reused ones (where a run follows the last at
once), with and without the stability guard (one diagnostics message per judgement).
"""

from compensators import LoopConfig, RunConfig
from hybrid_common import topics as tp
from hybrid_tools.launch import run_loop
from hybrid_tools.pool import LoopPool
from hybrid_tools.recording import read_recording
import pytest

pytestmark = pytest.mark.usefixtures('nodes')


def make(n, guard=''):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n, compensator='linear')
    return RunConfig(loop=loop, clock='lockstep', cycles=2.0, fine_steps=10, guard=guard)


def finals(rec):
    by = {}
    for st in rec.status:
        if st.get('state') in tuple(tp.PLANT_FINAL) + ('final',):
            by[st['node']] = st
    return by


def assert_last_diagnostics_recorded(path, guarded):
    rec = read_recording(path)
    fin = finals(rec)
    last = {}
    for d in rec.diagnostics:
        last[d['name']] = d
    # the computer's last report is its final one: the whole run's counts, after it stopped
    comp = last[tp.COMPUTER]
    assert comp['message'] != 'running'
    assert int(float(comp['values']['outputs'])) == fin[tp.COMPUTER]['outputs']
    # the plant's is published as it ends the run: every state it sent
    plant = last[tp.PLANT]
    assert int(float(plant['values']['states_published'])) == fin[tp.PLANT]['last_state_seq'] + 1
    if guarded:
        judged = sum(1 for d in rec.diagnostics if d['name'] == tp.GUARD)
        assert judged == fin[tp.GUARD]['reports'] == rec.guard['j'].size


@pytest.mark.parametrize('guard', ['', 'warn'])
def test_last_diagnostics_of_every_node_are_recorded(tmp_path, guard):
    run_loop(make(20.0, guard), str(tmp_path / 'fresh.mcap'))
    assert_last_diagnostics_recorded(str(tmp_path / 'fresh.mcap'), guard)
    with LoopPool() as pool:
        for k, n in enumerate((14.0, 17.0, 20.0)):
            path = str(tmp_path / f'pooled{k}.mcap')
            s = run_loop(make(n, guard), path, pool=pool)
            assert s['outcome'] == 'done'
            assert_last_diagnostics_recorded(path, guard)
        assert pool.replaced == 0
