"""
A run's outcome is about what happened (issue 32, items 4 and 5).

Item 4: a wall run's expected output count uses the delay in force at each sample, not the
one at t = 0.  Independent reference: the sample instants ``t_first + k T`` and their
releases ``s + tau(s) T`` computed here with ``numpy.interp`` on the schedule's breakpoints,
counted where the release falls by the run's end.

Item 5: a plant document's own ``limits`` (per state, in its units) decide the overload;
the reference simulation and the plant node stop at them; bad values are one line, exit 2.
"""

import math
from types import SimpleNamespace

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.plant import PlantError, PlantSpec, PRESETS
from compensators.sim import simulate
from hybrid_common import topics as tp
from hybrid_tools.outcome import check_outcome
import numpy as np
import pytest

N = 20
PERIOD = 2 * math.pi / N            # pitch, M_alpha = -1: 20 samples per cycle


def _points(text):
    """Breakpoints (t, tau/T) of a ``tau=...`` schedule text, read here independently."""
    body = text.split('=', 1)[1]
    return [tuple(float(v) for v in item.split(':')) for item in body.split(',')]


def _independent_count(text, period, t_first, t_end):
    """Count the samples at t_first + k T whose release s + tau(s) T is by t_end (1e-9 T)."""
    pts = _points(text)
    k = np.arange(int((t_end - t_first) / period) + 3)
    s = t_first + k * period
    tau = np.interp(s, [p[0] for p in pts], [p[1] for p in pts])   # held outside
    return int(np.sum(s + tau * period <= t_end + 1e-9 * period))


def _loop(text):
    return LoopConfig.make(mq=-1.0, samples_per_cycle=N, compensator='linear', schedule=text)


SCHEDULES = ['tau=0:1,5:3',               # the issue's: rising, 1 T at t = 0, 3 T from 5 s on
             'tau=0:3,5:1',               # falling: the t = 0 delay would under-count
             'tau=0:1,4:1,9:2.5,14:0.5',  # up, then down within the run
             'tau=0:0.5,18:4']            # rising to the very end


@pytest.mark.parametrize('text', SCHEDULES)
@pytest.mark.parametrize('t_first', [0.0, 0.137, 0.9])
@pytest.mark.parametrize('t_end', [3 * 2 * math.pi, 11.3, 2.0])
def test_outputs_due_counts_the_releases_within_the_run(text, t_first, t_end):
    loop = _loop(text)
    assert loop.outputs_due(t_end, t_first) == _independent_count(text, PERIOD, t_first,
                                                                  t_end)


def test_the_issues_run_expects_57_outputs_not_59():
    # --schedule tau=0:1,5:3 -N 20 --cycles 3, the computer's first sample 0.1 T into the
    # plant's run: it released 57, and 57 are due (the delay at t = 0 said about 59)
    loop, t_end, t_first = _loop('tau=0:1,5:3'), 3 * 2 * math.pi, 0.1 * PERIOD
    assert _independent_count('tau=0:1,5:3', PERIOD, t_first, t_end) == 57
    assert loop.outputs_due(t_end, t_first) == 57
    # a constant delay of 3 T: the same count, in closed form
    const = LoopConfig.make(mq=-1.0, samples_per_cycle=N, compensator='linear', tau_over_t=3.0)
    assert const.outputs_due(t_end, t_first) == 57
    assert math.floor((t_end - t_first - 3 * PERIOD) / PERIOD + 1e-9) + 1 == 57


def test_a_constant_delay_keeps_the_closed_form():
    for r in (0.0, 0.5, 1.0, 2.25):
        loop = LoopConfig.make(mq=-1.0, samples_per_cycle=N, compensator='linear', tau_over_t=r)
        for t_first in (0.0, 0.05, 0.4):
            for t_end in (0.1, 5.0, 18.85):
                want = max(0, math.floor((t_end - t_first - r * PERIOD) / PERIOD + 1e-9) + 1)
                assert loop.outputs_due(t_end, t_first) == want


def _wall_run(text):
    return RunConfig(loop=_loop(text), clock='wall', cycles=3.0, time_scale=5.0)


def _recording(run, outputs, t_first=0.0):
    """Return a finished wall run's recording as check_outcome reads it, and its timing."""
    plant = {'node': tp.PLANT, 'state': 'done', 't': run.t_end, 'last_state_seq': 9,
             'last_applied_seq': 9}
    comp = {'node': tp.COMPUTER, 'state': 'final', 'outputs': outputs, 'missed': 0,
            'stale': 0}
    rec = SimpleNamespace(damage=[], config=run, status=[plant, comp],
                          output={'t_sample': t_first + PERIOD * np.arange(outputs)},
                          counts={})
    msgs = {topic: {'lost': 0, 'extra': 0, 'received': n}
            for topic, n in tp.sent_counts(plant, comp, 'wall').items()}
    return rec, {'messages': msgs}


@pytest.mark.parametrize('text', ['tau=0:1,5:3', 'tau=0:3,5:1'])
def test_check_outcome_judges_a_scheduled_wall_run_by_the_delay_in_force(text):
    run = _wall_run(text)
    due = _independent_count(text, PERIOD, 0.0, run.t_end)
    rec, tm = _recording(run, due)
    assert check_outcome(run, rec, tm) == []            # complete: every output due
    rec, tm = _recording(run, due - 2)
    problems = check_outcome(run, rec, tm)              # two missing: said, with the count
    assert problems == [f'the computer released {due - 2} of about {due} outputs']


# ---- item 5: a plant document's limits -------------------------------------------------------

def _doc(**extra):
    doc = {'name': 'frame', 'parameters': {'k': 4.0e5, 'm': 1000.0, 'c': 2000.0},
           'states': ['x', 'v'], 'input': 'force',
           'A': [[0, 1], ['-k/m', '-c/m']], 'B': [0, '1/m'], 'K': [0, '-5000'],
           'natural_frequency': 'sqrt(k/m)', 'initial': [0.01, 0]}
    doc.update(extra)
    return doc


def _growing(**extra):
    """Return x' = a x without feedback: x(t) = x0 exp(a t), the overload in closed form."""
    doc = {'name': 'growth', 'parameters': {'a': 0.5}, 'states': ['x'], 'input': 'u',
           'A': [['a']], 'B': [1], 'K': [0], 'natural_frequency': 1.0, 'initial': [0.01],
           'allow_unstable': True}
    doc.update(extra)
    return doc


def test_a_document_without_limits_keeps_its_text_and_todays_limit():
    spec = PlantSpec.from_doc(_doc())
    assert 'limits' not in spec.text and 'limits' not in PRESETS['pitch'].text
    assert spec.resolve().state_limits(1.0e4) == (1.0e4, 1.0e4)
    assert PRESETS['pitch'].resolve().state_limits(1.0e4) == (1.0e4, 1.0e4)
    assert PRESETS['motor-load'].resolve().state_limits(5.0) == (5.0,) * 4


def test_a_documents_limits_are_per_state_and_capped_by_the_runs():
    plant = PlantSpec.from_doc(_doc(limits={'x': '0.5*m/1000', 'v': 3})).resolve()
    assert plant.state_limits(1.0e4) == (0.5, 3.0)
    assert plant.state_limits(2.0) == (0.5, 2.0)              # --overload still caps them
    assert plant.beyond((0.49, -2.9), plant.state_limits(1e4)) is None
    assert plant.beyond((-0.51, 0.0), plant.state_limits(1e4)) == 0
    assert plant.beyond((0.0, float('nan')), plant.state_limits(1e4)) == 1
    assert PlantSpec.from_doc(_doc(limits={'v': 1})).resolve().state_limits(9.0) == (9.0, 1.0)


def test_the_presets_carry_physical_limits_in_their_units():
    def lims(name):
        p = PRESETS[name].resolve()
        return dict(zip(p.states, p.state_limits(math.inf)))
    assert lims('sdof-actuator') == {'x': 0.25, 'v': math.inf, 'f': 2.5e5}       # m, N
    assert lims('two-storey') == {'x1': 0.15, 'v1': math.inf, 'x2': 0.3, 'v2': math.inf}
    b = lims('rths-benchmark')                                                 # m, kN
    assert b['xe'] == 0.05 and b['fa'] == 100.0 and b['sv'] == b['svd'] == math.inf


@pytest.mark.parametrize('n', [10, 37])
def test_the_reference_simulation_stops_at_the_documents_limit(n):
    # overload when 0.01 exp(0.5 t) > 1: the first sample after t = 2 ln 100
    loop = LoopConfig.make(plant=_growing(limits={'x': 1.0}), samples_per_cycle=n,
                           compensator='delay')
    period = 2 * math.pi / n
    j = math.floor(2 * math.log(100.0) / period) + 1
    tr = simulate(loop, 400, overload=1.0e4)
    assert tr.overload_at == pytest.approx(j * period, rel=1e-12)
    assert 0.01 * math.exp(0.5 * (j - 1) * period) <= 1.0 < 0.01 * math.exp(0.5 * j * period)
    # without the document's limit, today's 1e4: at 2 ln 1e6
    plain = LoopConfig.make(plant=_growing(), samples_per_cycle=n, compensator='delay')
    jj = math.floor(2 * math.log(1.0e6) / period) + 1
    assert simulate(plain, 400, overload=1.0e4).overload_at == pytest.approx(jj * period)


def test_an_uncompensated_benchmark_run_under_the_chirp_overloads():
    # the scenario's 'chirp, delay' run grew to 0.22 m of specimen displacement with outcome
    # done; the benchmark's 50 mm stops it at the first sample beyond
    loop = LoopConfig.make(plant='rths-benchmark', period=1.0 / 1024, tau_over_t=1.0,
                           compensator='delay',
                           excitation='chirp:f0=0.2,f1=8,duration=6,amp=1.5')
    free = simulate(loop, 5000)                              # no overload check
    beyond = np.flatnonzero(np.abs(free.state('xe')) > 0.05)
    assert beyond.size
    tr = simulate(loop, 5000, overload=1.0e4)
    assert tr.overload_at == pytest.approx(free.t[beyond[0]], rel=1e-12)
    assert tr.t.size == beyond[0]


HOSTILE = [('{x: -1}', 'must be > 0'), ('{x: 0}', 'must be > 0'), ('{x: -0.0}', 'must be > 0'),
           ('{x: .nan}', 'not finite'), ('{x: .inf}', 'not finite'), ('{x: -.inf}', 'not finite'),
           ('{x: 1e400}', 'not finite'), ('{x: 1e-400}', 'must be > 0'),
           ('{x: 5e-324}', None), ('{y: 1}', "'y' is not a state"),
           ('{Q: 1}', "'Q' is not a state"), ('{x: true}', 'expected a number'),
           ('{x: [1]}', 'expected a number'), ('{x: abc}', "unknown name 'abc'"),
           ("{x: '1/0'}", 'cannot be evaluated'), ('{x: 1, x: 2}', 'twice'),
           ('{}', 'limits must be a mapping'), ('[0.5, 1]', 'limits must be a mapping'),
           ('0.5', 'limits must be a mapping'), ('{1: 0.5}', 'is not a state'),
           ('{"x\\n\\u001b[31mhybrid: error: fake": 1}', 'is not a state')]


@pytest.mark.parametrize('value,needle', HOSTILE)
def test_hostile_limits_are_one_line_and_exit_2(tmp_path, hybrid_main, value, needle):
    body = ('name: frame\nparameters: {k: 4.0e5, m: 1000.0}\nstates: [x, v]\ninput: force\n'
            "A: [[0, 1], ['-k/m', -2]]\nB: [0, '1/m']\nK: [0, -5000]\n"
            f"natural_frequency: 'sqrt(k/m)'\ninitial: [0.01, 0]\nlimits: {value}\n")
    path = tmp_path / 'frame.yaml'
    path.write_text(body)
    out = tmp_path / 'out' / 'r.mcap'
    if needle is None:                  # the smallest positive double is a limit, if absurd
        assert PlantSpec.from_doc(_doc(limits={'x': 5e-324})).resolve().limits[0] == 5e-324
        return
    for args in (('roots', '--plant', path, '-N', 20),
                 ('run', '--plant', path, '-N', 20, '--out', out)):
        p = hybrid_main(*args)
        assert p.returncode == 2, (p.stdout, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('hybrid: error: '), p.stderr
        assert needle in lines[0] and 'Traceback' not in p.stderr
        assert '\x1b' not in p.stderr
        assert not (tmp_path / 'out').exists()


def test_limits_given_twice_in_a_recordings_json_are_refused():
    text = PlantSpec.from_doc(_doc(limits={'x': 0.5})).text
    twice = text.replace('"limits":{"x":0.5}', '"limits":{"x":0.5,"x":100}')
    assert twice != text
    with pytest.raises(PlantError, match="key 'x' twice"):
        PlantSpec.from_text(twice)


def test_the_run_configuration_of_a_plant_with_limits_round_trips():
    loop = LoopConfig.make(plant=_doc(limits={'x': 0.5}), samples_per_cycle=30,
                           compensator='linear')
    run = RunConfig(loop=loop, cycles=2.0)
    back = RunConfig.from_dict(run.to_dict())
    assert back == run and back.loop.model.state_limits(1e4) == (0.5, 1e4)
    with pytest.raises(ConfigError):
        LoopConfig.make(plant=_doc(limits={'x': -1}), samples_per_cycle=30)
