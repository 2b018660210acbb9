"""
The atlas, the advisor, the export to python-control, and ``--plant`` on the command line.

Provenance: atlas points are checked against ``hybrid limit``/``hybrid bound``'s own functions
(the same numbers, exactly); the advisor on the paper's pitch loop (M_Q from -0.2 to -2.0,
tau = T) against the paper's conclusion (model.md: linear prediction, about 30 samples per
cycle at unity damping); the export against the reference simulation (python-control's
``initial_response`` of the exported ``control.ss`` equals ``simulate`` to 1e-9 relative).
"""

import json
import runpy

from cliout import one_line_usage
from compensators.atlas import advise, atlas_grid, evaluate_point, range_values
from compensators.export import export_loop, python_control_source
from compensators.loop import eigenvalues
from compensators.loopconfig import LoopConfig
from compensators.plant import PRESETS
from compensators.rates import accuracy_bound, stability_limit
from compensators.sim import simulate
import control
import numpy as np
import pytest


@pytest.fixture
def hybrid(hybrid_main):
    return hybrid_main


def test_atlas_points_are_the_limit_and_bound_of_their_loops():
    loop = LoopConfig.make(plant='two-storey', samples_per_cycle=20)
    grid = atlas_grid(loop, 'k2', [5e6, 2e7], [0.5, 1.5], ['linear', 'input'])
    for comp, param, value, tau in grid:
        p = evaluate_point(loop, param, value, tau, comp)
        cfg = loop.replace(compensator=comp, tau_over_t=tau).with_plant_params(k2=value)
        assert p.limit == stability_limit(cfg).samples_per_cycle
        assert p.bound == accuracy_bound(cfg).samples_per_cycle
        assert p.wn == cfg.wn


def test_the_advisor_states_the_papers_conclusion_on_the_pitch_loop():
    loop = LoopConfig.make(mq=-1.0, samples_per_cycle=20)
    values = range_values(-2.0, -0.2, 7)
    comps = ('ideal', 'delay', 'linear', 'quadratic')
    pts = [evaluate_point(loop, *g[1:2], g[2], g[3], g[0])
           for g in atlas_grid(loop, 'mq', values, [1.0], comps)]
    adv = advise(loop, 'mq', -2.0, -0.2, [1.0], pts, comps, n_values=7)
    by = {c.name: c for c in adv.compensators}
    rec = adv.recommended
    assert rec['name'] == 'linear' and rec['accurate']
    # unity damping decides: at least 30 samples per cycle (model.md), 32.7 exactly
    assert 30.0 < rec['samples_per_cycle'] < 35.0 and rec['worst']['value'] == -2.0
    assert by['delay'].accurate_from > 5 * by['linear'].accurate_from
    assert by['quadratic'].stable_from > by['linear'].stable_from
    assert rec['period'] == pytest.approx(2 * np.pi / rec['samples_per_cycle'])


def test_advise_json_shape_and_text(hybrid):
    p = hybrid('advise', '--range', 'mq=-2.0:-0.2', '--points', '4', '--compensators',
               'delay linear', '--jobs', '1', '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert [c['name'] for c in d['compensators']] == ['delay', 'linear']
    assert set(d['compensators'][0]) >= {'name', 'stable_from', 'accurate_from', 'worst'}
    assert d['recommended']['name'] == 'linear'
    p = hybrid('advise', '--plant', 'sdof-actuator', '--range', 'zeta_n=0.02:0.1',
               '--points', '3', '--compensators', 'delay;input', '--jobs', '1')
    assert p.returncode == 0, p.stderr
    assert 'recommended:' in p.stdout


@pytest.mark.parametrize('args,words', [
    (('advise', '--range', 'mq'), 'NAME=LO:HI'),
    (('advise', '--range', 'mq=1:x'), 'two different numbers'),
    (('advise', '--range', 'zz=1:2'), 'no parameter'),
    (('advise', '--plant', 'motor-load', '--range', 'mq=1:2'), 'no parameter'),
    (('advise', '--range', 'mq=-2:-1', '--points', '1'), '--points'),
    (('advise', '--range', 'mq=-2:-1', '--compensators', 'warp'), 'unknown compensator'),
    (('atlas', '--values', '1:2:x', '--out', '/tmp/x'), 'LO:HI:COUNT'),
    (('atlas', '--plant', 'two-storey', '--values', '1,2', '--out', '/tmp/x'),
     '--param is required'),
    (('atlas', '--values=-1,-2', '--taus=-1', '--out', '/tmp/x'), 'outside'),
    (('export', '--plant', 'two-storey'), 'samples-per-cycle'),
    (('roots', '--plant', 'pich', '-N', '20'), 'unknown plant'),
    (('roots', '--plant', 'two-storey', '--set', 'k2', '-N', '20'), 'NAME=VALUE'),
    (('roots', '--plant', 'two-storey', '--set', 'k2=abc', '-N', '20'), 'not a number'),
    (('roots', '--set', 'k2=1', '--mq', '-1', '-N', '20'), '--mq and --ma'),
    (('run', '--plant', 'two-storey', '-N', '20', '--schedule', 'mq=0:-1,1:-2', '--out',
      '/tmp/never.mcap'), 'schedules are for the pitch plant'),
])
def test_design_commands_refuse_bad_input_in_one_line(hybrid, args, words):
    assert words in one_line_usage(hybrid(*args))


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


GOOD = """
name: spring
parameters: {k: 4.0, c: 0.4}
states: [x, v]
input: force
A: [[0, 1], [-k, -c]]
B: [0, 1]
K: [-1.0, -0.2]
natural_frequency: sqrt(k + 1)
initial: [1, 0]
"""


@pytest.mark.parametrize('text,words', [
    (GOOD.replace('A: [[0, 1], [-k, -c]]', 'A: [[0, 1]]'), 'A must be 2 x 2'),
    (GOOD.replace('A: [[0, 1], [-k, -c]]', 'A: [[0, 1, 2], [-k, -c, 0]]'), 'A must be 2 x 2'),
    (GOOD.replace('B: [0, 1]', 'B: [0, 1, 2]'), 'B must be 2 x 1'),
    (GOOD.replace('K: [-1.0, -0.2]', 'K: [-1.0]'), 'K must be 1 x 2'),
    (GOOD.replace('K: [-1.0, -0.2]', 'K: [.nan, 0]'), 'not finite'),
    (GOOD.replace('K: [-1.0, -0.2]', 'K: [50, 0]'), 'unstable'),
    (GOOD.replace('natural_frequency: sqrt(k + 1)\n', ''), 'natural_frequency'),
    (GOOD.replace('initial: [1, 0]', 'initial: [1]'), 'initial must be 2 x 1'),
    ('just text', 'mapping'),
    ('a: [1, 2', 'not valid YAML'),
])
def test_every_bad_plant_file_is_one_line_and_exit_2(hybrid, tmp_path, text, words):
    path = _write(tmp_path, 'p.yaml', text)
    assert words in one_line_usage(hybrid('roots', '--plant', path, '-N', '20'))


def test_a_plant_file_runs_the_model_commands(hybrid, tmp_path):
    path = _write(tmp_path, 'p.yaml', GOOD)
    p = hybrid('limit', '--plant', path, '-c', 'linear', '--json')
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['config']['plant']
    p = hybrid('roots', '--plant', path, '--set', 'c=0.1', '-N', '20')
    assert p.returncode == 0 and 'plant spring (c=0.1)' in p.stdout, p.stderr
    assert 'no plant file' in one_line_usage(hybrid('roots', '--plant', str(tmp_path / 'x.yaml'),
                                                    '-N', '20'))
    bin_path = tmp_path / 'b.yaml'
    bin_path.write_bytes(b'\xff\xfe\x00\x01')
    assert one_line_usage(hybrid('roots', '--plant', str(bin_path), '-N', '20'))


@pytest.mark.parametrize('plant', tuple(k for k, v in PRESETS.items() if v.resolve().x0.any()))
@pytest.mark.parametrize('comp,tau', [('linear', 1.0), ('foh', 0.6), ('miura-iwata', 1.4),
                                      ('input', 2.0)])
def test_export_loads_in_python_control_with_the_same_poles_and_response(plant, comp, tau):
    kw = {'mq': -0.6} if plant == 'pitch' else {}
    cfg = LoopConfig.make(plant=plant, samples_per_cycle=30, tau_over_t=tau, compensator=comp,
                          **kw)
    ns = {}
    exec(compile(python_control_source(export_loop(cfg)), 'exported', 'exec'), ns)
    sys_cl = ns['closed_loop']
    assert sys_cl.dt == cfg.period
    ours = eigenvalues(cfg, np.array([cfg.period]))[0]
    ours = np.sort_complex(ours[~np.isnan(ours)])
    theirs = np.sort_complex(control.poles(sys_cl))
    theirs = theirs[np.abs(theirs) > 1e-8]
    assert theirs.size == ours.size and np.max(np.abs(theirs - ours)) < 1e-9
    n = 80
    resp = control.initial_response(sys_cl, T=np.arange(n) * cfg.period, X0=ns['x0'])
    tr = simulate(cfg, n)
    want = np.c_[tr.x, tr.m, tr.y].T
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    assert np.max(np.abs(resp.outputs - want) / scale) < 1e-9


def test_export_command_writes_json_and_python_without_overwriting(hybrid, tmp_path):
    out = tmp_path / 'loop.json'
    p = hybrid('export', '--format', 'json', '--plant', 'motor-load', '-N', '40', '-c',
               'input', '--out', str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    assert d['dt'] == pytest.approx(2 * np.pi / (PRESETS['motor-load'].resolve().wn * 40))
    assert len(d['closed_loop']['A']) == len(d['closed_loop']['states'])
    before = out.read_text()
    assert 'exists' in one_line_usage(hybrid('export', '--plant', 'motor-load', '-N', '40',
                                             '--out', str(out)))
    assert out.read_text() == before
    py = tmp_path / 'loop.py'
    p = hybrid('export', '--mq', '-1', '-N', '20', '-c', 'linear', '--out', str(py))
    assert p.returncode == 0, p.stderr
    ns = runpy.run_path(str(py))
    assert ns['closed_loop'].nstates == len(ns['x0'])


def test_a_run_file_names_the_plant_and_its_parameters(hybrid, tmp_path):
    from hybrid_tools.cli import build_parser
    from hybrid_tools.runfile import load_run_file
    path = tmp_path / 'run.yaml'
    path.write_text('plant: two-storey\nset: {k2: 2.0e7, c2: 1.0e4}\nsamples_per_cycle: 40\n')
    words = load_run_file(str(path), build_parser())
    assert words == ['--plant=two-storey', '--set=k2=2.0e7', '--set=c2=1.0e4',
                     '--samples-per-cycle=40']
    path.write_text('plant: two-storey\nset: 3\n')
    assert 'mapping' in one_line_usage(hybrid('run', '--config', str(path), '--out',
                                              str(tmp_path / 'x.mcap')))


@pytest.mark.parametrize('extra, words', [(('--margin', '0.9'), '--margin must be'),
                                          (('--cycles', '-1'), '--measured'),
                                          (('--scheduler', 'nowhere'), 'tcp://HOST:PORT')])
def test_atlas_measured_options_are_checked_before_anything_runs(hybrid, tmp_path, extra, words):
    p = hybrid('atlas', '--values=-1', '--measured', *extra, '--out', str(tmp_path / 'a'))
    assert words in one_line_usage(p)
    assert not (tmp_path / 'a' / 'runs').exists()
