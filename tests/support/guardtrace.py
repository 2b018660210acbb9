"""The offline guard fed from the reference simulation, and the model's crossing instant."""

import math

from compensators import roots
from compensators.guard import StabilityGuard
from compensators.search import bisect
from compensators.sim import simulate


def run_guard(loop, n, **kw):
    """Feed the offline guard every sample of ``simulate(loop, n)``; (trace, reports)."""
    tr = simulate(loop, n, overload=1e4)
    g = StabilityGuard(loop, nominal_timing=True, **kw)
    reports = []
    for j in range(tr.t.size):
        k = j - int(math.ceil(loop.tau_over_t))
        if k >= 0:
            g.add_applied(k, loop.release_time(k))
        reports.append(g.add_sample(j, tr.t[j], tr.q[j], tr.alpha[j], tr.m[j]))
    return tr, reports


def crossing(loop, t_lo, t_hi):
    """Problem time at which the exact model at the scheduled gains turns unstable."""
    assert roots(loop.at(t_lo)).stable and not roots(loop.at(t_hi)).stable
    t_lo, t_hi = bisect(lambda t: not roots(loop.at(t)).stable, t_lo, t_hi, steps=50)
    return 0.5 * (t_lo + t_hi)
