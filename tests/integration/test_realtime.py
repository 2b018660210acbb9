"""
The wall-clock loop at real-time hybrid simulation rates, and what a late output does.

A 2 ms wall run with the latched release keeps every message (0 lost on every topic, from
the sequence counters to the publishers' final counts), records each frame's lateness, and
applies every output that arrived in time at its due instant exactly (the plant latches it in
problem time); across hosts with an outage, the ``newest`` policy applies no output once its
successor is due, where ``apply`` applies the backlog late, one after the other.
"""

import math

from compensators import LoopConfig, RunConfig
from hybrid_tools.analysis import final_reports, timing
from hybrid_tools.launch import run_loop
from hybrid_tools.outcome import check_outcome
from hybrid_tools.recording import read_recording
import numpy as np
import pytest


#: samples per cycle of the test loops: at 20 a stall of two samples made the loop grow and a
#: busy CI host ended a run in overload after 0.1 s; at 200 it stays stable with up to 20
#: samples of extra delay (largest |z| 0.9976, ``roots``), so what is tested is the transport
#: and the latching at these rates, not how long the machine can keep up
SAMPLES_PER_CYCLE = 200
#: plant steps per 2 ms sample: one.  At two (1 kHz) the plant process alone took 80-86 % of a
#: core at real-time priority, the four processes of a guarded run about 190 % of the two
#: cores, and any other load (the unit tier in another run) ended runs in overload; what these
#: tests check, the transport, the latch and the guard's verdicts, does not need the finer
#: steps (scripts/bench_realtime measures the finer ones)
FINE_2MS = 1


def _fast_loop(t_wall):
    ma = -(2 * math.pi / (SAMPLES_PER_CYCLE * t_wall)) ** 2         # time scale 1
    return LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=t_wall, tau_over_t=1.0,
                      compensator='delay')


def _cycles(seconds, t_wall):
    return seconds / (SAMPLES_PER_CYCLE * t_wall)


def _ran_or_said_why(plant, comp, tm):
    """
    Check that the run reached its end, or that a stall of the machine ended it, said.

    These tests' subject is the transport and the latch, not how long this machine keeps up
    at 1-2 ms (``scripts/bench_realtime`` measures that): a machine that stalls for tens of
    periods (seen early in a fresh clone's suite: 1 557 of 1 694 outputs late) makes even
    this loop, stable with 20 samples of extra delay, overload.  Then the lateness that did
    it must be in the run's own accounting: never an overload, or missing outputs, unexplained.
    """
    assert plant is not None and plant['state'] in ('done', 'overload'), plant
    if plant['state'] == 'overload':
        assert tm['arrived_late'] > 0 and tm['late_outputs'] > 0, (plant, tm)
    else:
        assert comp is not None and comp['outputs'] > 0, comp


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_a_2ms_wall_run_keeps_every_message_and_latches_on_time(tmp_path):
    loop = _fast_loop(0.002)
    run = RunConfig(loop=loop, clock='wall', cycles=_cycles(5.0, 0.002), fine_steps=FINE_2MS,
                    release='latched')
    s = run_loop(run, str(tmp_path / 'w.mcap'), verify=False)   # missed frames are counted
    rec = read_recording(s['file'])
    plant, comp = final_reports(rec)
    tm = timing(rec)
    _ran_or_said_why(plant, comp, tm)
    assert tm['lost'] == 0 and tm['reordered'] == 0
    for topic, v in tm['messages'].items():
        assert v['sent'] and v['lost'] == 0, (topic, v)
    out = rec.output
    assert out['j'].size == comp['outputs'] > (2000 if plant['state'] == 'done' else 0)
    assert np.all(np.isfinite(out['lateness'])) and tm['lateness']['n'] == out['j'].size
    # every output that arrived before the plant passed its instant took effect exactly then,
    # every other one later and was counted late (how many arrive in time is the machine's
    # load: scripts/bench_realtime prints it; a plant that applied on arrival would apply
    # early, one that missed its instants would not count them late)
    ts = dict(zip(out['j'].astype(int), out['t_sample']))
    behind = np.array([ta - (ts[int(j)] + loop.tau) for j, ta in
                       zip(rec.applied['j'], rec.applied['t_applied'])])
    exact = np.abs(behind) <= 1e-9 * loop.period
    assert np.all(behind[~exact] > 0)
    assert int(np.sum(~exact)) == tm['arrived_late']
    assert tm['late_outputs'] == int(np.sum(behind > 0.5 * loop.period))


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_a_1ms_latched_run_reaches_its_end_with_its_lateness_counted(tmp_path):
    # steps of 0.5 ms: the plant's ticker takes the outputs itself (POLL_BELOW)
    loop = _fast_loop(0.001)
    run = RunConfig(loop=loop, clock='wall', cycles=_cycles(3.0, 0.001), fine_steps=2,
                    release='latched')
    s = run_loop(run, str(tmp_path / 'w1.mcap'), verify=False)
    rec = read_recording(s['file'])
    plant, comp = final_reports(rec)
    tm = timing(rec)
    _ran_or_said_why(plant, comp, tm)
    assert tm['lost'] == 0 and rec.output['j'].size == comp['outputs']
    if comp['outputs'] <= 2000:       # of 3 001 samples: the frames it did not compute, said
        assert plant['state'] == 'overload' or comp['missed'] + comp['overruns'] > 0, comp
    ts = dict(zip(rec.output['j'].astype(int), rec.output['t_sample']))
    behind = np.array([ta - (ts[int(j)] + loop.tau) for j, ta in
                       zip(rec.applied['j'], rec.applied['t_applied'])])
    exact = np.abs(behind) <= 1e-9 * loop.period
    assert np.all(behind[~exact] > 0) and int(np.sum(~exact)) == tm['arrived_late']


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_a_2ms_guard_judging_every_fifth_sample_keeps_up(tmp_path):
    loop = _fast_loop(0.002)
    run = RunConfig(loop=loop, clock='wall', cycles=_cycles(3.0, 0.002), fine_steps=FINE_2MS,
                    release='latched', guard='warn', guard_every=5)
    s = run_loop(run, str(tmp_path / 'g.mcap'), verify=False)
    rec = read_recording(s['file'])
    plant, comp = final_reports(rec)
    tm = timing(rec)
    _ran_or_said_why(plant, comp, tm)
    assert tm['lost'] == 0 and tm['messages']['/guard/status']['lost'] == 0
    g = rec.guard
    assert np.all(g['j'].astype(int) % 5 == 0)
    judged = {int(j) for j in rec.output['j'] if int(j) % 5 == 0}
    verdicts = set(g['j'].astype(int).tolist())
    if verdicts != judged or (plant['state'] == 'done' and len(verdicts) <= 200):
        # the guard fell behind: only on a machine that stalled (one fresh clone's run missed
        # 227 frames, 849 of 1 282 outputs late, and the guard judged 140 of 259), and then
        # the run's own accounting must say so: never a shortfall called a whole run
        assert tm['missed'] > 0 or comp['overruns'] > 0, (tm, comp)
        assert check_outcome(run, rec, tm), 'a guard that fell behind, in a run called whole'
        return
    # every judged sample of the run has its verdict (none fell behind and was dropped)
    assert judged == verdicts


@pytest.mark.usefixtures('netns_root')
@pytest.mark.parametrize('policy', ['apply', 'newest'])
@pytest.mark.usefixtures('wall_clock')
def test_newest_output_policy_after_an_outage(tmp_path, policy):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=12, compensator='linear')
    run = RunConfig(loop=loop, clock='wall', cycles=2.5, fine_steps=10, hosts='netns',
                    link='outage=4:1.5', late_output=policy)
    s = run_loop(run, str(tmp_path / f'{policy}.mcap'))
    assert s['timing']['lost'] == 0
    rec = read_recording(s['file'])
    tm = timing(rec)
    ts = dict(zip(rec.output['j'].astype(int), rec.output['t_sample']))
    aj = rec.applied['j'].astype(int)
    assert np.all(np.diff(aj) > 0)                  # never an older output after a newer
    behind = np.array([ta - ts[int(j)] - loop.tau for j, ta in
                       zip(aj, rec.applied['t_applied'])])
    if policy == 'newest':
        # nothing applied once its successor was due; the backlog's stale ones skipped
        assert behind.max() < loop.period
        assert tm['skipped_stale'] >= 1
        assert tm['not_applied'] >= tm['skipped_stale']
    else:
        assert behind.max() >= loop.period and tm.get('skipped_stale', 0) == 0


@pytest.mark.usefixtures('nodes')
@pytest.mark.usefixtures('wall_clock')
def test_the_plant_starts_when_the_computer_reads_its_states(tmp_path):
    # provenance: the plant started on its own view of the match while the computer still
    # waited for its outputs' readers: 31 samples (0.31 s of problem time) ran on the initial
    # input before the computer's first, which it numbered 0, and the run said "done, 0
    # missed"; with a 1 ms start poll, 2 runs of 10 took the plant's sample 1 as frame 0
    loop = _fast_loop(0.002)
    run = RunConfig(loop=loop, clock='wall', cycles=_cycles(0.5, 0.002), fine_steps=2,
                    release='latched')
    s = run_loop(run, str(tmp_path / 'w.mcap'), verify=False)
    rec = read_recording(s['file'])
    said = [(st['node'], st['state']) for st in rec.status]
    assert said.index(('digital_computer', 'ready')) < said.index(('analog_plant', 'started'))
    plant, comp = final_reports(rec)
    first = float(rec.output['t_sample'][0])
    # the first frame takes the state of sample 0 (or its fine step): a later one is a stall
    # of the start, and then counted as missed frames, never hidden
    late = int(math.floor(first / loop.period + 1e-9))
    assert late == 0 or comp['missed'] >= late, (first, comp)
