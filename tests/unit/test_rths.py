"""
The RTHS benchmark preset and its criteria J1-J9 (issue 25).

Independent references: the control plant's frequency response against python-control's
feedback interconnection of the published blocks (servo-valve, actuator, specimen,
control-structure interaction, sensor gain: F1_input_file.m of the benchmark's reference code)
to 1e-9; the discretised numerical substructure against scipy's ``cont2discrete`` (zero-order
hold) to 1e-12; the reference building's modes against the benchmark's (3.61, 16.0, 38.1 Hz);
the criteria on hand-made signals whose lag and errors are known in closed form.
"""

import math

from compensators import LoopConfig
from compensators.benchmark import BUILDING_C, BUILDING_K, FLOOR_MASS
from compensators.criteria import criteria, CriteriaError, loop_criteria
from compensators.loop import loop_model
from compensators.plant import PRESETS
from compensators.sim import iterate_loop, reference_response, simulate
import control as ct
import numpy as np
import pytest
from scipy.signal import cont2discrete

SPEC = PRESETS['rths-benchmark']
T = 1.0 / 1024
LINEAR_25 = 'munroe:taps=2,degree=1,advance=25'


def _loop(comp=LINEAR_25, ex='synthetic:seed=1,pga=0.3,duration=3', **kw):
    return LoopConfig.make(plant='rths-benchmark', period=T, tau_over_t=1.0, compensator=comp,
                           excitation=ex, **kw)


# ---- the criteria ---------------------------------------------------------------------------

def test_criteria_of_signals_with_known_lag_and_errors():
    k = np.arange(4096)
    xt = np.sin(2 * math.pi * k / 512) + 0.3 * np.sin(2 * math.pi * k / 97)
    lag = 7
    xm = np.r_[np.zeros(lag), xt[:-lag]]                 # the target, 7 samples late
    ref = np.c_[xt, 2 * xt, 3 * xt]
    storeys = np.c_[2 * xt * 1.05, 3 * xt * 0.9]
    c = criteria(0.002, xt, xm, ref, storeys)
    assert c['lag_samples'] == lag and c['J1'] == pytest.approx(14.0)
    e = xm - xt
    assert c['J2'] == pytest.approx(100 * np.std(e, ddof=1) / np.std(xt, ddof=1), rel=1e-12)
    assert c['J3'] == pytest.approx(100 * np.max(np.abs(e)) / np.max(np.abs(xt)), rel=1e-12)
    assert c['J6'] == pytest.approx(5.0, rel=1e-12) and c['J8'] == pytest.approx(5.0, rel=1e-12)
    assert c['J7'] == pytest.approx(10.0, rel=1e-12) and c['J9'] == pytest.approx(10.0, rel=1e-12)
    # a measured signal a scaled, offset copy: J2 = 100 |a - 1| exactly, no lag
    c2 = criteria(0.002, xt, 0.9 * xt + 0.01, ref)
    assert c2['J1'] == 0.0 and c2['J2'] == pytest.approx(10.0, rel=1e-12)
    assert c2['J4'] == pytest.approx(10.0, rel=1e-12) and c2['J6'] is None


def test_criteria_refuse_what_cannot_be_scored():
    x = np.sin(np.arange(100) / 5.0)
    with pytest.raises(CriteriaError, match='different lengths'):
        criteria(0.01, x, x[:-1], np.c_[x, x, x])
    with pytest.raises(CriteriaError, match='constant'):
        criteria(0.01, np.zeros(100), x, np.c_[x, x, x])
    with pytest.raises(CriteriaError, match='at least 8'):
        criteria(0.01, x[:5], x[:5], np.c_[x, x, x][:5])


# ---- the preset against the published blocks -------------------------------------------

def test_control_plant_is_the_published_interconnection():
    p = SPEC.resolve()
    v = p.params
    s = ct.tf('s')
    ce = 2 * v['ze'] * math.sqrt(v['ke'] * v['me'])
    gest = 1 / (v['me'] * s ** 2 + ce * s + v['ke'])
    ga = 1 / (s + v['a3'])
    gs = v['a1b0'] / (s ** 2 + v['beta1'] * s + v['beta2'])
    g0 = ct.feedback(ga * gest, v['a2'] * s, -1)
    g_plant = v['gain'] * ct.feedback(gs * g0, 1, -1)
    w = 2 * math.pi * np.array([0.1, 1.0, 3.6, 16.0, 38.0, 100.0])
    ours = np.array([p.c @ np.linalg.solve(1j * wi * np.eye(5) - p.a, p.b) for wi in w])
    theirs = np.array([complex(g_plant(1j * wi)) for wi in w])
    assert np.max(np.abs(ours[:, 0] - theirs) / np.abs(theirs)) < 1e-9
    # the measured force (kN) is the specimen's dynamic stiffness times its displacement
    xe = theirs / v['gain']
    f = (v['me'] * (1j * w) ** 2 + ce * 1j * w + v['ke']) * xe / 1000.0
    assert np.max(np.abs(ours[:, 1] - f) / np.abs(f)) < 1e-9


def test_numerical_substructure_is_the_building_less_the_specimen_held_over_t():
    p = SPEC.resolve().at_period(T)
    v = p.params
    m = np.eye(3) * FLOOR_MASS
    k, c = np.array(BUILDING_K), np.array(BUILDING_C)
    m[0, 0] -= v['me']
    k[0, 0] -= v['ke']
    c[0, 0] -= 2 * v['ze'] * math.sqrt(v['ke'] * v['me'])
    mi = np.linalg.inv(m)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-mi @ k, -mi @ c]])
    # inputs: the measured force (kN) on storey 1, the ground acceleration on the whole mass
    b = np.zeros((6, 2))
    b[3:, 0] = -mi @ np.array([1000.0, 0, 0])
    b[3:, 1] = -mi @ (np.eye(3) * FLOOR_MASS) @ np.ones(3)
    ad, bd, *_ = cont2discrete((a, b, np.eye(6), np.zeros((6, 2))), T, method='zoh')
    assert np.max(np.abs(p.law_a - ad)) < 1e-12
    assert np.max(np.abs(p.law_b[:, 1] - bd[:, 0])) < 1e-12 * np.max(np.abs(bd[:, 0]))
    assert np.max(np.abs(p.exc_law_b - bd[:, 1])) < 1e-12 * np.max(np.abs(bd[:, 1]))
    assert np.all(p.law_b[:, 0] == 0) and list(p.law_c) == [1, 0, 0, 0, 0, 0]


def test_reference_building_has_the_benchmarks_modes():
    ref = SPEC.resolve().reference
    s = np.linalg.eigvals(ref['a'])
    hz = np.sort(np.abs(s[s.imag > 0]) / (2 * math.pi))
    assert hz == pytest.approx([3.612, 15.997, 38.086], abs=2e-3)
    zeta = -s.real / np.abs(s)
    assert np.allclose(np.sort(zeta), 0.05, atol=2e-3)


def test_the_continuous_law_is_discretised_at_each_period():
    cfg = _loop()
    periods = np.array([T, T / 2, T / 4])
    batched = loop_model(cfg, periods)
    for i, t in enumerate(periods):
        one = loop_model(cfg.replace(period=float(t)))
        assert np.max(np.abs(batched.matrix[i] - one.matrix[0])) == 0.0
    assert not np.allclose(loop_model(cfg.replace(period=T / 2)).matrix[0], batched.matrix[0])


def test_benchmark_loop_reference_simulation_equals_the_model():
    cfg = _loop()
    n = 2000
    tr = simulate(cfg, n)
    it = iterate_loop(cfg, n)
    scale = np.max(np.abs(it[:, :5]), axis=0)
    assert np.max(np.abs(tr.x - it[:, :5]) / scale) < 1e-11
    assert tr.law_states.shape == (n, 6)


def test_compensation_of_the_actuator_delay_is_what_tracks():
    # the uncompensated loop (computation delay one sample, the actuator's ~24 ms lag) is
    # unstable at the building's first mode; extrapolating over the actuator's lag tracks
    from compensators.rates import roots
    bad, good = _loop('delay'), _loop()
    assert not roots(bad).stable and roots(good).stable
    cb = loop_criteria(bad, *_scored(bad))
    cg = loop_criteria(good, *_scored(good))
    assert cb['J1'] > 20.0 and cg['J1'] < 5.0            # ms
    assert cg['J2'] < 0.3 * cb['J2'] and cg['J4'] < 0.1 * cb['J4']
    r = reference_response(good, np.array([0.0, 0.5]))
    assert r.shape == (2, 3) and np.all(r[0] == 0.0)


def _scored(cfg):
    tr = simulate(cfg, int(3.5 / cfg.period))
    return tr.t, tr.x, tr.m, tr.law_states


# ---- the adaptive time series compensator ------------------------------------------------

def _fed(est, delay, seconds=3.0, period=1.0 / 1024):
    t = np.arange(int(seconds / period)) * period
    # slow content (omega D < 0.3): ATS's second-order Taylor model of the delay holds; at
    # 4 Hz and 35 ms it would be biased (a1 31.7 ms, the model's own limit, not the fit's)
    u = 0.01 * np.sin(2 * math.pi * 0.7 * t) + 0.004 * np.sin(2 * math.pi * 1.3 * t + 0.3)
    xm = 0.01 * np.sin(2 * math.pi * 0.7 * (t - delay)) + 0.004 * np.sin(
        2 * math.pi * 1.3 * (t - delay) + 0.3)
    trail = []
    for k in range(t.size):
        est.note(u[k], xm[k], u[k])
        trail.append(est.a)
    return np.array(trail)


def test_ats_fit_converges_on_a_pure_delay_within_its_rate_limits():
    from compensators.ats import AtsEstimator, AtsSettings
    st = AtsSettings()
    est = AtsEstimator(st, 1.0 / 1024)
    trail = _fed(est, 0.035)
    a0, a1, a2 = est.a
    # a command that leads a pure delay D: u(t) = x_m(t + D) ~ x_m + D v_m + D^2/2 a_m
    assert a0 == pytest.approx(1.0, abs=1e-3) and a1 / a0 == pytest.approx(0.035, abs=5e-4)
    assert a2 == pytest.approx(0.035 ** 2 / 2, rel=0.05)
    assert est.delay == pytest.approx(0.035, abs=5e-4) and est.fits > 100
    step = np.abs(np.diff(trail, axis=0)).max(axis=0)
    per_fit = np.array(st.rates) * st.every / 1024
    assert np.all(step <= per_fit * (1 + 1e-12))            # never faster than its rate
    lo, hi = st.bounds
    assert np.all(trail >= np.array(lo) - 1e-15) and np.all(trail <= np.array(hi) + 1e-15)


def test_ats_fit_stays_in_bounds_for_a_delay_beyond_them():
    from compensators.ats import AtsEstimator, AtsSettings
    est = AtsEstimator(AtsSettings(), 1.0 / 1024)
    _fed(est, 0.09)
    assert est.a[1] == pytest.approx(0.06, abs=1e-12)      # a1max: clipped, not extrapolated
    quiet = AtsEstimator(AtsSettings(threshold=1.0), 1.0 / 1024)
    _fed(quiet, 0.035)
    assert quiet.fits == 0 and quiet.a == AtsSettings().initial


@pytest.mark.parametrize('spec,needle', [
    ('ats:every=1.5', 'whole number'), ('ats:a1=0.1', 'above a1max'),
    ('ats:window=0', 'ats window'), ('ats:lead=1', 'unknown key')])
def test_bad_ats_settings_are_one_line(spec, needle):
    from compensators import ConfigError, parse_compensator
    with pytest.raises(ConfigError, match=needle):
        parse_compensator(spec)


def test_ats_in_the_benchmark_loop_and_the_guard_that_follows_it():
    from compensators import RunConfig
    from compensators.guard import simulate_guarded
    cfg = _loop('ats', ex='synthetic:seed=1,pga=0.3,duration=6')
    assert cfg.compensator.spec == 'ats' and len(cfg.coeffs) == 3
    run = RunConfig(loop=cfg, cycles=8, guard='warn', fine_steps=2)     # 2.2 s
    tr, reports = simulate_guarded(run)
    plain = simulate(cfg, tr.t.size)
    assert np.array_equal(plain.y, tr.y)                    # the guard only watches
    # the published start (a1 = 20 ms) is short of this actuator's lag: the model says
    # unstable at first; the fit moves the taps until the loop they make is stable
    assert reports[0].level == 'ALARM' and reports[0].predicted_radius > 1.0
    assert reports[-1].predicted_radius < 1.0 and reports[-1].level != 'ALARM'
    assert 20.0 < reports[-1].advance < 40.0                # a1/a0 in periods of 1/1024 s
    c_ats = loop_criteria(cfg, *_scored(cfg))
    c_none = loop_criteria(_loop('delay'), *_scored(_loop('delay')))
    assert c_ats['J1'] < 0.25 * c_none['J1'] and c_ats['J2'] < 0.5 * c_none['J2']


# ---- ensembles: the hypercube and bad input ------------------------------------------------

def test_ensemble_points_are_a_seeded_stratified_hypercube():
    from hybrid_tools.ensemble import ensemble_points, parse_perturbations
    perts = parse_perturbations(['ke=1e6:1.2e6', 'a3=1:5'], _loop())
    a = ensemble_points(perts, 10, 3)
    assert a == ensemble_points(perts, 10, 3) and a != ensemble_points(perts, 10, 4)
    for p in perts:
        v = np.array([pt[p.name] for pt in a])
        cells = np.floor((v - p.lo) / (p.hi - p.lo) * 10).astype(int)
        assert sorted(cells) == list(range(10))            # one point in every stratum


@pytest.mark.parametrize('extra,needle', [
    (['--perturb', 'mass=1:2'], "no parameter 'mass'"),
    (['--perturb', 'ke=2:1'], 'finite LO < HI'),
    (['--perturb', 'ke=1:2', '--perturb', 'ke=1:3'], 'given twice'),
    (['--perturb', 'ke'], 'NAME=LO:HI'),
    (['--points', '0'], '--points must be'),
    (['--compensators', 'delay;delay'], 'twice'),
    (['--compensators', 'delay;warp'], 'unknown compensator'),
])
def test_bad_ensembles_exit_2(hybrid_main, tmp_path, extra, needle):
    p = hybrid_main('ensemble', '--plant', 'rths-benchmark', '--period', str(T), '--excite',
                    'sine:f=1,amp=1', '--out', str(tmp_path / 'e'), *extra)
    assert p.returncode == 2 and needle in p.stderr and 'Traceback' not in p.stderr, p
    assert not (tmp_path / 'e' / 'ensemble.json').exists()


def test_an_ensemble_needs_an_excited_plant_with_a_reference(hybrid_main, tmp_path):
    for args in (['--plant', 'sdof-actuator', '-N', '40', '--excite', 'sine:f=1,amp=1',
                  '--perturb', 'mass=900:1100'],
                 ['--plant', 'rths-benchmark', '--period', str(T)]):
        p = hybrid_main('ensemble', '--out', str(tmp_path / 'e'), *args)
        assert p.returncode == 2 and 'plant with a reference' in p.stderr, p
