"""
The locus tracker's fast path makes the greedy's choices, ties and clashes included.

``compensators.rates._track`` takes each root's nearest candidate when those are distinct and
walks the greedy (closest pairs first, ties in (root, candidate) order) only when two roots
want one candidate; the reference here walks the greedy at every step.  Exact equality of
index arrays: the same float distances decide both.
"""

from compensators import rates
import numpy as np
import pytest


def greedy_track(z, z_start):
    zz = np.where(np.isnan(z), 1e9, z)
    rows, ref, out = zz.tolist(), list(z_start[0]), []
    r, s = z_start.shape[1], z.shape[1]
    for row in rows:
        pick = rates._greedy_pick(row, ref, r, s)
        out.append(pick)
        ref = [row[b] for b in pick]
    return np.array(out, dtype=int)


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('r,s', [(3, 3), (3, 5), (4, 9), (5, 6)])
def test_fast_path_equals_the_greedy(seed, r, s):
    rng = np.random.default_rng(seed)
    p = 400
    # a slow drift (most steps take the fast path) with jumps, clashes and exact ties
    z = np.cumsum(rng.normal(size=(p, s)) + 1j * rng.normal(size=(p, s)), axis=0) * 0.05
    z[::37] = rng.normal(size=(len(z[::37]), s))              # jumps: roots swap, clash
    z[::11, 1] = z[::11, 0]                                  # two equal candidates
    z[5::23, -1] = np.nan                                    # a dropped root
    z_start = np.repeat(z[:1, :r] + 0.01, p, axis=0)
    got = rates._track(z, z_start)
    want = greedy_track(z, z_start)
    np.testing.assert_array_equal(got, want)


def test_fewer_candidates_than_roots_is_the_greedy():
    z = np.array([[0.1 + 0.1j, 0.5], [0.2, 0.4 + 0.1j]])
    z_start = np.array([[0.1, 0.4, 0.9]] * 2, dtype=complex)
    np.testing.assert_array_equal(rates._track(z, z_start), greedy_track(z, z_start))
