"""Scheduled plant parameters in lockstep runs: the recording equals the reference."""

from cases import SCHEDULED
from compensators import LoopConfig, RunConfig
from compensators.sim import simulate
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest

RISE = 'mq=0:-0.2,3:-0.2,8:-1.0;ma=0:-1,6:-1.5'
CASES = SCHEDULED


@pytest.mark.usefixtures('nodes')
@pytest.mark.parametrize('comp,tau', CASES)
def test_lockstep_run_with_a_schedule_equals_the_reference(tmp_path, comp, tau):
    loop = LoopConfig.make(samples_per_cycle=16, compensator=comp, tau_over_t=tau,
                           schedule=RISE)
    run = RunConfig(loop=loop, clock='lockstep', cycles=2.0, fine_steps=10)
    s = run_loop(run, str(tmp_path / 's.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    assert rec.config == run and rec.config.loop.schedule == loop.schedule
    out = rec.output
    assert out['j'].size == run.n_samples
    ref = simulate(loop, out['j'].size)
    scale = max(np.max(np.abs(ref.q)), np.max(np.abs(ref.alpha)), 1.0)
    for ours, theirs in ((out['Q'], ref.q), (out['alpha'], ref.alpha), (out['m'], ref.m),
                         (out['y'], ref.y)):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * scale
