"""
A run's outcome is about what happened, through real node processes (issue 32, items 4, 5).

Lockstep runs only (load-independent): a run whose delay follows a rising schedule ends
``done`` with every output due applied; a plant whose document gives its own overload limit
stops as an overload where the closed form of its growth crosses that limit (the plant checks
every fine step, the reference every sample: within a period), not at the run's 1e4.
"""

import math

from compensators import LoopConfig, RunConfig
from compensators.sim import simulate
from hybrid_tools.analysis import final_reports
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import pytest


@pytest.mark.usefixtures('nodes')
def test_a_lockstep_run_with_a_rising_delay_is_done(tmp_path):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear',
                           schedule='tau=0:1,5:3')
    run = RunConfig(loop=loop, cycles=3.0, fine_steps=2)
    s = run_loop(run, str(tmp_path / 'rise.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    t_end = 3 * 2 * math.pi
    # every sample's output whose release (with the delay in force then) falls in the run
    due = sum(1 for j in range(run.n_samples)
              if j * loop.period + loop.tau_over_t_at(j * loop.period) * loop.period
              <= t_end + 1e-9 * loop.period)
    assert rec.applied['j'].size == due == loop.outputs_due(t_end) == 58


@pytest.mark.usefixtures('nodes')
def test_a_documents_limit_ends_the_run_as_an_overload(tmp_path):
    doc = {'name': 'growth', 'parameters': {'a': 0.5}, 'states': ['x'], 'input': 'u',
           'A': [['a']], 'B': [1], 'K': [0], 'natural_frequency': 1.0, 'initial': [0.01],
           'allow_unstable': True, 'limits': {'x': 1.0}}
    loop = LoopConfig.make(plant=doc, samples_per_cycle=10, compensator='delay')
    run = RunConfig(loop=loop, cycles=3.0, fine_steps=4)
    s = run_loop(run, str(tmp_path / 'growth.mcap'))
    assert s['outcome'] == 'overload'
    plant, _ = final_reports(read_recording(s['file']))
    assert plant['state'] == 'overload'
    # 0.01 exp(0.5 t) = 1 at t = 2 ln 100 = 9.21 s (1e4 would be at 27.6 s, after the end)
    t_cross = 2 * math.log(100.0)
    assert t_cross <= plant['t'] <= t_cross + loop.period / run.fine_steps + 1e-9
    assert abs(plant['x']['x']) > 1.0
    ref = simulate(loop, run.n_samples, overload=run.overload)
    assert ref.overload_at - loop.period <= plant['t'] <= ref.overload_at + 1e-12
