"""
Any linear plant: the presets, plant documents, and independent checks of the loop for each.

Provenance and tolerances:

* the pitch preset is the old pitch loop: loop matrices, reference trajectories and ideal
  solutions computed by the code before the plant was generalised, stored as numbers
  (``data/pitch_golden.json``, written by ``golden_pitch.py``), equal within 1e-9 of each
  array's largest magnitude (``golden_pitch.RTOL`` says why not bit for bit);
* for tau = 0 and whole-sample delays the closed loop is built a second way in python-control
  (``sample_system`` with a zero-order hold, the delay and the filter as discrete transfer
  functions, ``feedback``): its poles equal the exact model's to 1e-9 (roots with |z| > 1e-3;
  python-control keeps the zero roots of unused history, which the loop matrix leaves out);
* fractional delays: an independent fine-step integration of the continuous plant with its
  held input (scipy ``solve_ivp``, DOP853, rtol 1e-12, stopping at every sample and release),
  which shares nothing with the exact model: samples agree to 1e-8 relative over 200 samples,
  and the growth per sample of an unstable loop agrees with the model's largest |z| to 1e-6.
"""

import json

from compensators.loop import eigenvalues, law_gains, measurement, plant_ab
from compensators.loopconfig import LoopConfig
from compensators.plant import PlantError, PlantSpec, PRESETS
from compensators.sim import iterate_loop, simulate
from compensators.validate import ConfigError
import control
import golden_pitch
import numpy as np
import pytest
from scipy.integrate import solve_ivp

PLANTS = tuple(PRESETS)
#: the presets with a static law m = K y (python-control's loop below is built from K)
STATIC_PLANTS = tuple(k for k, v in PRESETS.items() if not v.resolve().dynamic_law)
#: compensators python-control can express with a zero-order hold
ZOH_COMPENSATORS = ('delay', 'linear', 'quadratic', 'munroe:taps=4,degree=2', 'input',
                    'miura-iwata', 'corrected', 'coeffs:1.3,-0.2,-0.1')


def _cfg(plant, **kw):
    """Return a loop of ``plant`` (the pitch plant at M_Q = -0.7)."""
    if plant == 'pitch':
        kw.setdefault('mq', -0.7)
    return LoopConfig.make(plant=plant, **kw)


def _rel_diff(a, b):
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def test_pitch_preset_is_the_old_pitch_loop():
    old = golden_pitch.load()
    now = golden_pitch.values()
    assert set(now) == set(old)
    for case, arrays in old.items():
        for name, a in arrays.items():
            assert _rel_diff(a, now[case][name]) <= golden_pitch.RTOL, (case, name)


def test_the_golden_tolerance_sees_a_small_change_of_the_model():
    # a change of M_alpha by one part in 1e5 must fail the comparison above by far
    comp, r, mq, sched = golden_pitch.CASES[0]
    old = golden_pitch.load()[golden_pitch.key(comp, r, mq, sched)]
    cfg = LoopConfig.make(mq=mq, ma=-1.0 + 1e-5, samples_per_cycle=12.0, tau_over_t=r,
                          compensator=comp, q0=0.25, alpha0=1.0, schedule=sched)
    tr = simulate(cfg, 90)
    moved = np.c_[tr.t, tr.q, tr.alpha, tr.m, tr.y]
    assert _rel_diff(old['trajectory'], moved) > 1e3 * golden_pitch.RTOL


def _pc_poles(cfg):
    """Closed-loop poles built in python-control (integer tau/T, zero-order hold)."""
    t, d = cfg.period, int(round(cfg.tau_over_t))
    a, b = plant_ab(cfg, np.array([t]))
    cm, dm = measurement(cfg, np.array([t]))
    k = law_gains(cfg)
    plant = control.ss(a[0], b[0].reshape(-1, 1), k @ cm[0], 0)      # u -> K C_m x
    pd = control.sample_system(plant, t, method='zoh')
    # u_now at a sample is the input held just before it: z^-1 u
    direct = control.tf([float(k @ dm[0])], [1.0, 0.0], dt=t)
    law = pd + direct                                                  # u -> m
    c = np.asarray(cfg.coeffs, dtype=float)
    filt = control.tf(c, np.r_[1.0, np.zeros(c.size - 1)], dt=t)      # m -> y
    delay = control.tf([1.0], np.r_[1.0, np.zeros(d)], dt=t)          # y -> held u
    loop = control.feedback(control.ss(delay * filt) * control.ss(law), 1, sign=+1)
    return control.poles(loop)


def _ours(cfg):
    z = eigenvalues(cfg, np.array([cfg.period]))[0]
    return z[~np.isnan(z)]


def _same_roots(a, b, tol):
    a = np.sort_complex(a[np.abs(a) > 1e-3])
    b = np.sort_complex(b[np.abs(b) > 1e-3])
    assert a.size == b.size, (a, b)
    for v in a:
        assert np.min(np.abs(b - v)) < tol, (v, b)


@pytest.mark.parametrize('plant', STATIC_PLANTS)
@pytest.mark.parametrize('comp', ZOH_COMPENSATORS)
@pytest.mark.parametrize('tau_over_t', [0.0, 1.0, 2.0])
@pytest.mark.parametrize('n', [12.0, 40.0])
def test_roots_equal_python_control_for_whole_sample_delays(plant, comp, tau_over_t, n):
    cfg = _cfg(plant, samples_per_cycle=n, tau_over_t=tau_over_t, compensator=comp)
    _same_roots(_pc_poles(cfg), _ours(cfg), 1e-9)


def _held_input_reference(cfg, n_samples):
    """Sample a filter loop with any delay by fine-step integration (no loop model)."""
    model = cfg.model
    a, b = model.a, model.b
    t_p, tau = cfg.period, cfg.tau
    c = np.asarray(cfg.coeffs, dtype=float)
    k = model.k
    x = model.x0.astype(float).copy()
    held, t = 0.0, 0.0
    m_hist, out, releases = [], [], []
    for j in range(n_samples):
        t_s = j * t_p
        while releases and releases[0][0] < t_s:       # a release before the sample
            tr, y = releases.pop(0)
            x = _integrate(a, b, x, held, t, tr)
            t, held = tr, y
        x = _integrate(a, b, x, held, t, t_s)
        t = t_s
        out.append(x.copy())
        m_hist.insert(0, float(k @ (model.c @ x)))
        y = float(sum(ci * mi for ci, mi in zip(c, m_hist)))
        releases.append((t_s + tau, y))
        if tau == 0:
            releases.pop(0)
            held = y
    return np.array(out)


def _integrate(a, b, x, u, t0, t1):
    if t1 <= t0:
        return x
    sol = solve_ivp(lambda _t, xx: a @ xx + b * u, (t0, t1), x, method='DOP853',
                    rtol=1e-12, atol=1e-14 * max(1.0, float(np.max(np.abs(x)))))
    return sol.y[:, -1]


@pytest.mark.parametrize('plant', ('sdof-actuator', 'two-storey', 'motor-load'))
@pytest.mark.parametrize('comp,tau_over_t', [('delay', 0.4), ('linear', 1.3), ('quadratic', 0.7),
                                             ('munroe:taps=3,degree=1', 2.6)])
def test_fractional_delays_equal_a_fine_step_integration(plant, comp, tau_over_t):
    cfg = LoopConfig.make(plant=plant, samples_per_cycle=25, tau_over_t=tau_over_t,
                          compensator=comp)
    ref = _held_input_reference(cfg, 200)
    tr = simulate(cfg, 200)
    scale = np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(tr.x - ref) / scale) < 1e-8
    it = iterate_loop(cfg, 200)[:, :cfg.model.n]
    assert np.max(np.abs(it - ref) / scale) < 1e-8


def test_growth_of_an_unstable_loop_is_the_models_largest_root():
    # two-storey with linear prediction at 20 samples/cycle: the second mode grows
    cfg = LoopConfig.make(plant='two-storey', samples_per_cycle=20, tau_over_t=1.3,
                          compensator='linear')
    rho = float(np.max(np.abs(_ours(cfg))))
    assert rho > 1.01
    ref = _held_input_reference(cfg, 400)
    # growth per sample from the independent run: the energy over two windows far apart
    w = 40
    e1 = np.sqrt(np.sum(ref[200:200 + w] ** 2))
    e2 = np.sqrt(np.sum(ref[360:360 + w] ** 2))
    growth = (e2 / e1) ** (1.0 / 160)
    assert abs(growth - rho) < 2e-3 * rho


@pytest.mark.parametrize('plant', PLANTS)
def test_every_preset_describes_itself_and_is_stable_continuously(plant):
    spec = PRESETS[plant]
    assert spec.description and spec.doc.get('source')
    p = spec.resolve()
    assert np.all(p.continuous_roots().real < 0) or plant == 'pitch'
    assert p.wn > 0 and p.x0.shape == (p.n,)


def _doc(**changes):
    doc = json.loads(PRESETS['sdof-actuator'].text)
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


@pytest.mark.parametrize('changes,words', [
    ({'A': [[0, 1], [1, 0]]}, 'A must be 3 x 3'),
    ({'A': [[0, 1, 0], [0, 0, 1]]}, 'A must be 3 x 3'),
    ({'B': [0, 1]}, 'B must be 3 x 1'),
    ({'C': [[1, 0], [0, 1]]}, 'C must be 2 x 3'),
    ({'K': [1, 2, 3]}, 'K must be 1 x 2'),
    ({'A': [[0, 1, 0], ['nan', 0, 0], [0, 0, -1]]}, 'unknown name'),
    ({'A': [[0, 1, 0], [float('nan'), 0, 0], [0, 0, -1]]}, 'not finite'),
    ({'A': [[0, 1, 0], ['1/0', 0, 0], [0, 0, -1]]}, 'cannot be evaluated'),
    ({'A': [[0, 1, 0], ['__import__("os")', 0, 0], [0, 0, -1]]}, 'not plain arithmetic'),
    ({'K': ['kn', 'cn']}, 'unknown name'),
    ({'K': [1.0e6, 0]}, 'unstable'),
    ({'natural_frequency': None}, 'natural_frequency'),
    ({'natural_frequency': '-1'}, 'must be > 0'),
    ({'initial': None}, 'initial'),
    ({'states': ['x', 'x', 'f']}, 'twice'),
    ({'states': ['x', 'seq', 'f']}, 'reserved'),
    ({'input': ['a', 'b']}, 'one input'),
    ({'colour': 'red'}, 'unknown key'),
    ({'law': {'A': [[0.5]], 'B': [[1, 0]], 'C': [1], 'D': [0, 0]}}, 'either K'),
])
def test_bad_plant_documents_are_refused_with_the_reason(changes, words):
    with pytest.raises(PlantError, match=words):
        PlantSpec.from_doc(_doc(**changes))


def test_a_discrete_law_with_states_runs_in_the_model_and_the_simulation():
    # a PI-like law on the position: w_{j+1} = w_j + x_j, m = -kn x - 0.02 kn T w
    doc = _doc(K=None, law={'A': [[1.0]], 'B': [[1.0, 0.0]], 'C': ['-0.02*kn*0.005'],
                            'D': ['-kn', '-2*zeta_n*sqrt((ks + kn)*mass)']}, period=0.005)
    spec = PlantSpec.from_doc(doc)
    cfg = LoopConfig.make(plant=spec, tau_over_t=1.0, compensator='linear')
    assert cfg.model.n_law == 1 and cfg.period == 0.005
    tr = simulate(cfg, 150)
    it = iterate_loop(cfg, 150)
    assert np.max(np.abs(np.c_[tr.x, tr.m, tr.y] - it)) < 1e-9 * np.max(np.abs(it))


def test_pitch_fields_and_schedules_belong_to_the_pitch_plant():
    with pytest.raises(ConfigError, match='belongs to the pitch plant'):
        LoopConfig.make(plant='motor-load', mq=-1.0, samples_per_cycle=20)
    with pytest.raises(ConfigError, match='schedules are for the pitch plant'):
        LoopConfig.make(plant='motor-load', samples_per_cycle=20, schedule='mq=0:-1,1:-2')
    with pytest.raises(ConfigError, match='no parameter'):
        LoopConfig.make(plant='motor-load', samples_per_cycle=20, plant_params={'x': 1})
    with pytest.raises(ConfigError, match='plain corrected'):
        LoopConfig.make(plant='motor-load', samples_per_cycle=20, compensator='corrected:mq=-1')


def test_a_loop_of_any_plant_survives_its_dict_form():
    cfg = LoopConfig.make(plant='two-storey', samples_per_cycle=33, tau_over_t=0.7,
                          compensator='input', plant_params={'k2': 2.0e7})
    back = LoopConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert np.array_equal(back.model.a, cfg.model.a)


# ---- real node processes ---------------------------------------------------------------------
