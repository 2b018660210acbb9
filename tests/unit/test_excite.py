"""
Excited loops (issue 25): the excitation's grammar, its signal, the exact excited loop.

Independent references: the chirp and sine against their closed forms written here; a record
against numpy's interpolation of the file's samples; the event-driven reference simulation
(``simulate``: the analog side integrating g's interpolation between the sample instants, the
computer adding F g) against the loop model's input columns iterated (``iterate_loop``), to
1e-12 relative; the loop's frequency response from the excitation against python-control's
sampled plant (``sample_system``: zero-order hold for the input u, first-order hold, its
triangle hold, for g) closed through the one-sample delay and the law, to 1e-10 relative.
"""

import json
import math

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.excite import (Excitation, ExcitationError, parse_excitation,
                                 STANDARD_GRAVITY, synthetic_motion)
from compensators.loop import excitation_response
from compensators.sim import forced_response, ideal_solution, iterate_loop, simulate
import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

CHIRP = 'chirp:f0=0.1,f1=8,duration=3,amp=2'
SYNTH = 'synthetic:seed=3,pga=0.3,duration=4'

#: a plant whose discrete law takes the excitation: a sampled first-order filter of the
#: measured position plus a feed-forward of g (every input column of the model is used)
LAW_DOC = {
    'name': 'law-excited', 'parameters': {'k': 400.0, 'c': 4.0},
    'states': ['x', 'v'], 'input': 'force', 'outputs': ['x'],
    'A': [[0, 1], ['-k', '-c']], 'B': [0, 1], 'C': [[1, 0]],
    'law': {'A': [[0.5]], 'B': [[1.0]], 'C': [-50.0], 'D': [-100.0]},
    'period': 0.01, 'initial': [0.01, 0],
    'excitation': {'name': 'g', 'plant': [0, -1], 'law': {'B': [0.3], 'D': -0.7}},
}


def _sdof(ex, comp='delay', r=1.0, n=40):
    return LoopConfig.make(plant='sdof-actuator', samples_per_cycle=n, tau_over_t=r,
                           compensator=comp, excitation=ex)


# ---- the grammar and the signal ---------------------------------------------------------

def test_chirp_and_sine_are_their_closed_forms():
    t = np.linspace(0, 4, 997)
    ex = parse_excitation(CHIRP)
    ph = 0.1 * t + (8 - 0.1) * t * t / (2 * 3)
    want = np.where(t <= 3, 2 * np.sin(2 * math.pi * ph), 0.0)
    assert np.max(np.abs(ex.at(t) - want)) < 1e-12
    s = parse_excitation('sine:f=2.5,amp=0.1')
    assert np.max(np.abs(s.at(t) - 0.1 * np.sin(5 * math.pi * t))) < 1e-15
    assert s.at(-1.0) == 0.0 and isinstance(s.at(0.3), float)


def test_record_is_read_checked_and_carried_by_its_samples(tmp_path):
    f = tmp_path / 'quake.csv'
    f.write_text('# a header comment\ntime,acc\n0,0\n0.01, 0.5\n0.02;-0.25\n0.05 1.0\n')
    ex = parse_excitation(f'record:{f},scale=2')
    assert ex.times == (0.0, 0.01, 0.02, 0.05) and ex.values == (0.0, 0.5, -0.25, 1.0)
    t = np.array([0.0, 0.005, 0.015, 0.035, 0.05, 0.06])
    want = np.interp(t, ex.times, np.array(ex.values) * 2)
    want[t > 0.05] = 0.0
    assert np.max(np.abs(ex.at(t) - want)) < 1e-15
    back = Excitation.from_text(ex.to_text())
    assert back == ex and len(ex.sha256) == 64
    doc = json.loads(ex.to_text())
    doc['values'][1] = 0.6                       # altered after the fact: refused
    with pytest.raises(ExcitationError, match='SHA-256'):
        Excitation.from_text(json.dumps(doc))


def test_synthetic_motion_is_seeded_scaled_and_enveloped():
    t, a = synthetic_motion(3, 0.3, 4.0)
    a = np.array(a)
    assert np.max(np.abs(a)) == pytest.approx(0.3 * STANDARD_GRAVITY, rel=1e-12)
    assert np.array_equal(a, np.array(synthetic_motion(3, 0.3, 4.0)[1]))
    assert not np.array_equal(a, np.array(synthetic_motion(4, 0.3, 4.0)[1]))
    peak = np.max(np.abs(a))
    assert a[0] == 0.0 and abs(a[-1]) < 1e-12 * peak and np.max(np.abs(a[-20:])) < 0.2 * peak
    ex = parse_excitation(SYNTH)
    assert ex.duration == 4.0 and ex.at(4.5) == 0.0
    assert Excitation.from_text(ex.to_text()) == ex


@pytest.mark.parametrize('spec,needle', [
    ('wave:f=1', 'must be one of chirp'),
    ('chirp:f0=1,f1=2,duration=3', 'amp missing'),
    ('chirp:f0=1,f1=2,duration=3,amp=1,amp=2', 'given twice'),
    ('sine:f=x,amp=1', 'f must be a number'),
    ('sine:f=1,amp=inf', 'must be finite'),
    ('sine:f=-1,amp=1', 'f must be > 0'),
    ('sine:freq=1,amp=1', 'unknown key'),
    ('sine', 'give its values'),
    ('synthetic:seed=1.5,pga=0.3,duration=10', 'whole number'),
    ('synthetic:seed=1,pga=0,duration=10', 'pga must be > 0'),
    ('record:', 'give the file'),
    ('record:/nonexistent/q.csv', 'cannot read'),
])
def test_bad_specs_are_one_line(spec, needle):
    with pytest.raises(ExcitationError, match=needle) as e:
        parse_excitation(spec)
    assert '\n' not in str(e.value)


@pytest.mark.parametrize('text,needle', [
    ('0,0\n0,1\n', 'does not increase'),
    ('0,0\n1,nan\n', 'not finite'),
    ('0,0\n1,2,3\n', 'two columns'),
    ('0,0\nx,y\n', 'line 2, column 1: not a number'),
    ('-1,0\n1,2\n', 'start at >= 0'),
    ('0,0\n', 'at least two'),
    ('', 'at least two'),
])
def test_bad_record_files_are_one_line(tmp_path, text, needle):
    f = tmp_path / 'r.csv'
    f.write_text(text)
    with pytest.raises(ExcitationError, match=needle):
        parse_excitation(f'record:{f}')


def test_binary_record_and_directory_are_refused(tmp_path):
    f = tmp_path / 'r.csv'
    f.write_bytes(b'\xff\xfe\x00binary')
    with pytest.raises(ExcitationError, match='not text'):
        parse_excitation(f'record:{f}')
    with pytest.raises(ExcitationError, match='directory'):
        parse_excitation(f'record:{tmp_path}')


def test_where_it_enters_is_the_plant_documents():
    with pytest.raises(ConfigError, match='pitch plant declares no excitation'):
        LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, excitation='sine:f=0.1,amp=1')
    with pytest.raises(ConfigError, match='declares no excitation input'):
        LoopConfig.make(plant='two-storey', samples_per_cycle=20, excitation='sine:f=1,amp=1')
    with pytest.raises(ConfigError, match='Nyquist'):
        _sdof('sine:f=60,amp=1')                 # T = 8.8 ms: Nyquist 56.6 Hz
    with pytest.raises(ConfigError, match='miura-iwata'):
        _sdof('sine:f=1,amp=1', comp='miura-iwata')
    bad = dict(LAW_DOC, excitation={'plant': [0, 0], 'law': 0})
    with pytest.raises(ConfigError, match='enters nowhere'):
        LoopConfig.make(plant=bad)


def test_the_excitation_is_part_of_the_run_configuration():
    loop = _sdof(CHIRP)
    run = RunConfig(loop=loop, cycles=3)
    back = RunConfig.from_dict(json.loads(run.to_json()))
    assert back == run and back.loop.excitation == loop.excitation
    plain = RunConfig(loop=_sdof(None), cycles=3)
    assert 'excitation' not in plain.to_dict()          # older runs keep their text and digest
    assert plain.digest() != run.digest()


# ---- the exact excited loop --------------------------------------------------------------

@pytest.mark.parametrize('comp,r', [('delay', 1.0), ('delay', 0.4), ('linear', 1.0),
                                    ('foh', 0.3), ('quadratic', 1.6), ('input', 1.0),
                                    ('corrected', 1.0), ('ideal', 0.0)])
@pytest.mark.parametrize('ex', ['sine:f=3,amp=0.5', CHIRP, SYNTH])
def test_reference_simulation_equals_the_excited_loop_model(comp, r, ex):
    cfg = _sdof(ex, comp=comp, r=r)
    tr = simulate(cfg, 300)
    it = iterate_loop(cfg, 300)
    scale = np.max(np.abs(it[:, :3]), axis=0)
    assert np.max(np.abs(tr.x - it[:, :3]) / scale) < 1e-12
    assert np.max(np.abs(tr.m - it[:, 3])) <= 1e-12 * max(np.max(np.abs(it[:, 3])), 1e-300)
    free = simulate(_sdof(None, comp=comp, r=r), 300)
    assert np.max(np.abs(tr.x - free.x) / scale) > 1e-3     # the excitation did something


@pytest.mark.parametrize('r', [0.0, 0.5, 1.0, 2.25])
def test_a_discrete_law_takes_the_excitation_too(r):
    cfg = LoopConfig.make(plant=LAW_DOC, tau_over_t=r, excitation=CHIRP.replace('f1=8', 'f1=20'))
    tr = simulate(cfg, 400)
    it = iterate_loop(cfg, 400)
    assert np.max(np.abs(tr.x - it[:, :2]) / np.max(np.abs(it[:, :2]), axis=0)) < 1e-12
    assert np.max(np.abs(tr.y - it[:, 3])) < 1e-12 * np.max(np.abs(it[:, 3]))


def test_frequency_response_against_python_control():
    cfg = _sdof('sine:f=1,amp=1')
    m, t = cfg.model, cfg.period
    plant = ct.ss(m.a, np.column_stack([m.b, m.exc_e]), np.eye(3), np.zeros((3, 2)))
    pu = ct.sample_system(plant[:, 0], t, method='zoh')
    pg = ct.sample_system(plant[:, 1], t, method='foh')
    f = np.array([0.0, 0.5, 1.0, 2.0, 2.83, 5.0, 20.0])
    z = np.exp(2j * np.pi * f * t)
    kc = m.k @ m.c
    ours = excitation_response(cfg, f)
    # x = Pu u + Pg g and u = z^-1 K C x (tau = T, no compensation)
    want = np.array([np.linalg.solve(np.eye(3) - np.outer(pu(zi)[:, 0], kc) / zi, pg(zi)[:, 0])
                     for zi in z])
    for k, name in enumerate(m.states):      # relative to each state's largest response
        assert np.max(np.abs(ours[name] - want[:, k])) <= 1e-10 * np.max(np.abs(want[:, k]))
    assert np.max(np.abs(ours['m'] - want @ kc)) <= 1e-10 * np.max(np.abs(want @ kc))
    with pytest.raises(ValueError, match='Nyquist'):
        excitation_response(cfg, [60.0])
    with pytest.raises(ValueError, match='no excitation'):
        excitation_response(_sdof(None), [1.0])


def test_forced_response_is_the_excited_loop_less_the_free_one():
    cfg = _sdof(SYNTH, comp='quadratic')
    both = iterate_loop(cfg, 250)
    free = iterate_loop(cfg.replace(excitation=None), 250)
    forced = forced_response(cfg, 250)
    assert np.max(np.abs(both - free - forced)) <= 1e-12 * np.max(np.abs(both), axis=0).max()


@pytest.mark.parametrize('ex', [CHIRP, 'sine:f=4,amp=1', SYNTH])
def test_ideal_excited_solution_against_scipy(ex):
    # an independent integration (DOP853, tight tolerances) of the same continuous loop; the
    # ideal interpolates g linearly on fine steps: 5e-4 of the largest value (a chirp's end,
    # where g steps to zero, is the worst)
    cfg = _sdof(ex)
    a, e = cfg.model.closed_loop(), cfg.model.exc_e
    t = np.linspace(0, 4.2, 601)
    sol = solve_ivp(lambda tt, x: a @ x + e * cfg.excitation_at(tt), (0, 4.2), cfg.x0,
                    t_eval=t, rtol=1e-11, atol=1e-14, method='DOP853', max_step=1e-3)
    ours = ideal_solution(cfg, t[::-1])[::-1]             # any order of times
    scale = np.max(np.abs(sol.y.T), axis=0)
    assert np.max(np.abs(ours - sol.y.T) / scale) < 5e-4


@pytest.mark.parametrize('args,needle', [
    (['--excite', 'wave:f=1'], 'must be one of chirp'),
    (['--excite', 'record:/nonexistent.csv'], 'cannot read'),
    (['--excite', 'sine:f=1,amp=1', '--plant', 'pitch', '--mq', '-1'], 'no excitation'),
])
def test_cli_bad_excitations_exit_2(hybrid_main, tmp_path, args, needle):
    base = ['run', '-N', '20', '--out', str(tmp_path / 'x.mcap')]
    if '--plant' not in args:
        base += ['--plant', 'sdof-actuator']
    p = hybrid_main(*base, *args)
    assert p.returncode == 2, p
    assert needle in p.stderr and 'Traceback' not in p.stderr
    assert not (tmp_path / 'x.mcap').exists()


def test_exported_excited_loop_in_python_control_is_the_reference():
    from compensators.export import export_loop, python_control_source
    cfg = _sdof(SYNTH, comp='linear', r=0.6)
    ns = {}
    exec(compile(python_control_source(export_loop(cfg)), 'exported', 'exec'), ns)
    sys_cl = ns['closed_loop']
    n = 300
    t = np.arange(n) * cfg.period
    g = cfg.excitation_at(t)
    u = np.vstack([np.zeros(n), g])
    resp = ct.forced_response(sys_cl, T=t, U=u, X0=ns['x0'] - ns['N1'] * g[0])
    tr = simulate(cfg, n)
    want = np.c_[tr.x, tr.m, tr.y].T
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    assert np.max(np.abs(resp.outputs - want) / scale) < 1e-9


def test_the_response_command_gives_the_steady_state_of_the_event_simulation(hybrid_main):
    # hybrid response solves (zI - M) S = N0 + N1 z; independently, the event simulation driven
    # by a sine settles to |H| sin(w t + arg H) at the samples (|z| 0.9935: after 2000 samples
    # the transient is below 2e-6 of its start; tolerance 1e-5 relative)
    import json
    from compensators import LoopConfig
    from compensators.sim import simulate
    f = 2.683
    p = hybrid_main('response', '--plant', 'sdof-actuator', '-N', '40', '-c', 'linear',
                    '--excite', f'sine:f={f},amp=1', '--freqs', f'0.5,{f}', '--json')
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['freqs_hz'] == [0.5, f] and set(d['response']) == {'x', 'v', 'f', 'm', 'y'}
    cfg = LoopConfig.make(plant='sdof-actuator', samples_per_cycle=40, compensator='linear',
                          excitation=f'sine:f={f},amp=1')
    tr = simulate(cfg, 3000)
    w = 2 * np.pi * f
    t = tr.t[2000:]
    basis = np.c_[np.sin(w * t), np.cos(w * t)]
    for k, col in (('x', tr.x[2000:, 0]), ('v', tr.x[2000:, 1]), ('y', tr.y[2000:])):
        (a, b), *_ = np.linalg.lstsq(basis, col, rcond=None)
        gain, phase = d['response'][k]['gain'][1], d['response'][k]['phase_deg'][1]
        assert np.hypot(a, b) == pytest.approx(gain, rel=1e-5)
        assert np.degrees(np.arctan2(b, a)) == pytest.approx(phase, abs=1e-3)


@pytest.mark.parametrize('args,needle', [
    ((), 'give --excite'),
    (('--excite', 'sine:f=1,amp=1', '--freqs', '0.1,x'), 'comma-separated'),
    (('--excite', 'sine:f=1,amp=1', '--freqs', '1e6'), 'below the Nyquist'),
    (('--excite', 'sine:f=1,amp=1', '--points', '1'), '--points must be'),
])
def test_bad_response_requests_are_one_line(hybrid_main, args, needle):
    p = hybrid_main('response', '--plant', 'sdof-actuator', '-N', '40', '-c', 'linear', *args)
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_an_unstable_loop_has_no_response(hybrid_main):
    p = hybrid_main('response', '--plant', 'rths-benchmark', '-T', '0.0009765625', '-c', 'delay',
                    '--excite', 'sine:f=1,amp=1')
    assert p.returncode == 1 and 'unstable' in p.stderr
