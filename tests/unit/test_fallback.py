"""
The guard's fallback: policies, the bumpless switch, the guarded reference, the scenario.

Independent references: after a switch, the sampled signals satisfy the characteristic
recursion of the new law's loop matrix (``compensators.loop``, built without the simulation's
switching code) to 1e-9; the law ``fallback:auto`` picks is the one ``stability_limit`` (its
own scan and bisection) gives the largest margin; the scheduled ideal solution against
scipy's DOP853 at rtol 1e-12 (to 1e-9 absolute on a unit initial state).  Integration: the
``hybrid scenario helicopter`` command (three lockstep runs through real node processes)
against the reference simulation with the guard in the loop, to 1e-9 relative.
"""

import json
import os

from compensators import ConfigError, LoopConfig, RunConfig, stability_limit
from compensators.compensator import AUTO_FALLBACKS
from compensators.guard import simulate_guarded
from compensators.loop import loop_matrix
from compensators.runconfig import GuardPolicy
from compensators.schedule import HELICOPTER
from compensators.sim import BUMPLESS_SAMPLES, ideal_solution, simulate
import numpy as np
import pytest
from scipy.integrate import solve_ivp


def _loop(comp='quadratic', **kw):
    kw.setdefault('samples_per_cycle', 16.0)
    if 'mq' not in kw and 'schedule' not in kw:
        kw['schedule'] = HELICOPTER
    return LoopConfig.make(compensator=comp, **kw)


# ---- policies -------------------------------------------------------------------------------

def test_policy_text_and_the_compensator_table():
    assert GuardPolicy.parse('') is None
    assert GuardPolicy.parse(' stop ').text == 'stop'
    p = GuardPolicy.parse('fallback:munroe:degree=1,taps=3')
    assert p.target.spec == 'munroe:taps=3,degree=1' and not p.auto
    assert GuardPolicy.parse('fallback:auto').auto
    run = RunConfig(loop=_loop(), guard='fallback:auto')
    specs = [c.spec for c in run.compensators]
    assert specs[0] == 'quadratic' and 'quadratic' not in specs[1:]
    assert set(specs[1:]) == set(AUTO_FALLBACKS) - {'quadratic'}
    assert [c.spec for c in RunConfig(loop=_loop(), guard='fallback:linear').compensators] == \
        ['quadratic', 'linear']
    assert len(RunConfig(loop=_loop(), guard='warn').compensators) == 1
    # the policy survives the trip through the recordings' metadata
    again = RunConfig.from_dict(json.loads(json.dumps(run.to_dict())))
    assert again.compensators == run.compensators


@pytest.mark.parametrize('comp,policy,needle', [
    ('quadratic', 'fallback:nope', 'unknown compensator'),
    ('quadratic', 'fallback:foh', 'acts in the analog plant'),
    ('quadratic', 'fallback:miura-iwata', 'acts in the analog plant'),
    ('foh', 'fallback:auto', 'foh acts in the analog plant'),
    ('corrected', 'fallback:linear', 'acts in the analog plant'),
    ('quadratic', 'fallback:quadratic', 'already uses'),
    ('quadratic', 'fallback:ideal', 'tau/T must be 0'),
    ('quadratic', 'fallback:', 'needs a compensator or auto'),
    ('quadratic', 'fallback', 'guard policy must be one of'),
    ('quadratic', 'fallback:munroe:taps=40,degree=1', 'taps must be 1..12'),
])
def test_bad_fallbacks_are_refused(comp, policy, needle):
    with pytest.raises(ConfigError, match=needle):
        RunConfig(loop=_loop(comp), guard=policy)


@pytest.mark.parametrize('policy', ['fallback:foh', 'fallback:nope', 'fallback:'])
def test_bad_fallback_on_the_command_line_exits_2_before_anything_runs(hybrid_main, tmp_path,
                                                                       policy):
    out = tmp_path / 'x.mcap'
    p = hybrid_main('run', '--schedule', HELICOPTER, '-N', '16', '-c', 'quadratic', '--guard',
                    policy, '--out', str(out))
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and 'Traceback' not in p.stderr
    assert not out.exists() and os.listdir(tmp_path) == []


# ---- the switch ------------------------------------------------------------------------------

@pytest.mark.parametrize('old,new', [('quadratic', 'linear'), ('linear', 'input'),
                                     ('input', 'quadratic'), ('delay', 'munroe:taps=4,degree=2')])
def test_the_switch_is_bumpless_then_exactly_the_new_law(old, new):
    loop = LoopConfig.make(-0.6, -1.0, samples_per_cycle=24, compensator=old)
    table = (loop.compensator, loop.with_compensator(new).compensator)
    js = 30
    plain = simulate(loop, 80)
    tr = simulate(loop, 80, switches=[(js, 1)], compensators=table)
    assert tr.switches == ((js, 0, 1),)
    # the same up to the switch, and at the switch sample the old law's output (no step)
    assert np.array_equal(tr.y[:js + 1], plain.y[:js + 1])
    assert np.array_equal(tr.q[:js + 1], plain.q[:js + 1])
    # then the new law plus a difference that falls linearly to zero in BUMPLESS_SAMPLES
    new_cfg = loop.with_compensator(new)
    if new_cfg.compensator.kind == 'input':
        law = tr.m                                  # input compensation: y_j = m_j
    else:
        c = new_cfg.coeffs
        m_plain = loop.mq * tr.q + loop.ma * tr.alpha
        law = np.array([sum(c[i] * m_plain[j - i] for i in range(c.size)) for j in range(80)])
    offset = tr.y[js] - law[js]
    for k in range(BUMPLESS_SAMPLES + 3):
        want = offset * max(0.0, 1.0 - k / BUMPLESS_SAMPLES)
        assert tr.y[js + k] - law[js + k] == pytest.approx(want, abs=1e-12), k


@pytest.mark.parametrize('old,new', [('quadratic', 'linear'), ('linear', 'input'),
                                     ('input', 'quadratic')])
def test_after_the_switch_the_loop_has_the_new_laws_roots(old, new):
    loop = LoopConfig.make(-0.6, -1.0, samples_per_cycle=24, compensator=old)
    new_cfg = loop.with_compensator(new)
    table = (loop.compensator, new_cfg.compensator)
    js, n = 20, 90
    tr = simulate(loop, n, switches=[(js, 1)], compensators=table)
    mat = loop_matrix(new_cfg)
    p = np.real(np.poly(np.linalg.eigvals(mat)))   # characteristic polynomial, degree S
    s = p.size - 1
    j0 = js + BUMPLESS_SAMPLES                     # free-running under the new law from here
    for x in (tr.q, tr.alpha):
        res = [p @ x[j:j - s - 1:-1] if j - s - 1 >= 0 else p @ x[j::-1]
               for j in range(j0 + s, n)]
        assert np.max(np.abs(res)) <= 1e-9 * np.max(np.abs(x[j0:])), (old, new)
    # and the old law's recursion does not hold there (the check can fail)
    p_old = np.real(np.poly(np.linalg.eigvals(loop_matrix(loop))))
    s_old = p_old.size - 1
    res_old = [p_old @ tr.alpha[j:j - s_old - 1:-1] for j in range(j0 + s_old + 1, n)]
    assert np.max(np.abs(res_old)) > 1e-6 * np.max(np.abs(tr.alpha[j0:]))


# ---- the guard in the loop (reference) -------------------------------------------------------

def test_auto_picks_the_largest_margin_by_an_independent_limit():
    run = RunConfig(loop=_loop(), guard='fallback:auto', cycles=20.0)
    tr, reports = simulate_guarded(run)
    assert tr.overload_at is None and len(tr.switches) == 1
    j, a, b = tr.switches[0]
    alarm = next(r for r in reports if r.level == 'ALARM')
    assert j == alarm.j + 1 and a == 0                # the next sample after the first ALARM
    here = run.loop.at(alarm.t)
    margins = {}
    for i, comp in enumerate(run.compensators[1:], 1):
        lim = stability_limit(here.with_compensator(comp)).samples_per_cycle
        margins[i] = here.samples_per_cycle / lim if lim else float('inf')
    assert b == max(margins, key=margins.get)
    assert run.compensators[b].spec == 'linear'
    # and it completes: the chosen law is stable for the rest of the schedule
    assert all(r.predicted_radius < 1.0 for r in reports if r.j > j)


def test_a_fixed_fallback_can_be_the_wrong_choice_and_the_guard_says_so():
    # the uncompensated loop at 16 samples/cycle is itself unstable for M_Q above about -0.65
    run = RunConfig(loop=_loop(), guard='fallback:delay', cycles=20.0)
    tr, reports = simulate_guarded(run)
    (j, _, _), = tr.switches
    later = [r for r in reports if r.j > j and r.level == 'ALARM']
    assert later and all(r.compensator == 1 for r in later)
    assert later[0].mq > -0.65 and all(r.switch_to is None for r in later)   # none left


def test_scheduled_ideal_solution_matches_scipy():
    loop = _loop(schedule=HELICOPTER + ';ma=0:-1,50:-1,90:-2.5')
    t = np.linspace(0.0, 120.0, 901)

    def f(tt, x):
        mq, ma = loop.gains_at(tt)
        return [mq * x[0] + ma * x[1], x[0]]
    ref = solve_ivp(f, (0.0, 120.0), [loop.q0, loop.alpha0], t_eval=t, rtol=1e-12, atol=1e-14,
                    method='DOP853')
    np.testing.assert_allclose(ideal_solution(loop, t), ref.y.T, rtol=0, atol=1e-9)
    # constant gains: the closed form, unchanged
    flat = LoopConfig.make(-0.2, -1.0, samples_per_cycle=16)
    assert ideal_solution(flat, t).shape == (t.size, 2)


# ---- real runs --------------------------------------------------------------------------------
