"""
The loop over sample rates: roots, root loci, stability limit, accuracy bound.

Samples per cycle N = 2 pi / (wn T); tau/T is held fixed along a sweep (as in the paper,
where tau = T at every rate).  Results are frozen dataclasses with ``to_dict()``.
"""

from dataclasses import asdict, dataclass
import math

import numpy as np

from .loop import eigenvalues, z_to_s
from .search import bisect

__all__ = ['AccuracyBound', 'accuracy_bound', 'complex_pairs', 'delay_margin', 'DelayMargin',
           'limit_and_bands', 'LIMIT_TOL', 'Locus', 'locus', 'MAX_EXTRA_DELAY', 'N_MAX', 'N_MIN',
           'principal_measures', 'Roots', 'roots', 'spectral_radius', 'stability_limit',
           'StabilityLimit', 'stable_bands', 'unstable_bands']

N_MIN, N_MAX = 2.0, 1000.0
#: a crossing of |z| = 1 is bisected to this many samples/cycle (from the scan's 0.2 % steps:
#: 14-21 halvings; at 0.005 a limit of 13.9242 was printed 13.93)
LIMIT_TOL = 1e-6
#: rates a stability scan evaluates at once (it stops at the first unstable block)
_SCAN_BLOCK = 384
_TRACK_TOP = 4000.0
_TRACK_RATIO = 1.01


def complex_pairs(values):
    """[[re, im], ...] of complex values (JSON-ready)."""
    return [[float(v.real), float(v.imag)] for v in np.asarray(values).ravel()]


def _periods(cfg, n):
    return 2.0 * math.pi / (cfg.wn * np.asarray(n, dtype=float))


@dataclass(frozen=True)
class Locus:
    """
    Root locus over samples per cycle.

    Attributes
    ----------
    n : ndarray (P,)
        Samples per cycle, as requested.
    periods : ndarray (P,)
    z, s : ndarray (P, S) complex
        Roots (NaN where a structural zero root was dropped).
    principal : ndarray (P, S) bool
    tracked : ndarray (P, R) int
        For each continuous root (``continuous``), the index of the root that continues it.
    continuous : ndarray (R,) complex

    """

    n: np.ndarray
    periods: np.ndarray
    z: np.ndarray
    s: np.ndarray
    principal: np.ndarray
    tracked: np.ndarray = None
    continuous: np.ndarray = None

    @property
    def spectral_radius(self):
        return np.nanmax(np.abs(self.z), axis=1)


def _track(z, z_start):
    """
    Principal roots followed by continuation: an index array (P, R), root of each start.

    ``z`` is ordered from the highest rate to the lowest; ``z_start`` (P, R) are where the
    R continuous roots sit at each rate (exp(s_c T)).  Each step keeps, for every continuous
    root, the distinct root closest to its previous principal root: for two roots the best
    pair, for more the closest pairs taken first.
    """
    p, s = z.shape
    r = z_start.shape[1]
    idx = np.zeros((p, r), dtype=int)
    zz = np.where(np.isnan(z), 1e9, z)
    off = ~np.eye(s, dtype=bool)
    if r == 2:
        return _track_pair(z, zz, z_start, off)
    # a dropped zero root stays far away (1e9).  When every root's nearest candidate (the first
    # of equal ones) is another, those are the greedy's picks (_greedy_pick), ties included: a
    # root's entry for its nearest candidate comes before its others in the greedy's order, and
    # no other root takes that candidate first.  Only when two roots want the same candidate is
    # the greedy walked.  From the second step on, a root's nearest candidate depends only on
    # which candidate it took the step before, so each step's nearest-of-every-candidate is
    # tabulated in a few array operations (blocks sized to _TRACK_VALUES) and the walk is a
    # chain of look-ups: the same distances and the same first minimum as step by step
    rows = zz.tolist()
    ref = list(z_start[0])
    picks = []
    if p and s:
        d = [[abs(x - ra) for x in rows[0]] for ra in ref]
        pick = [v.index(min(v)) for v in d]
        if s < r or len(set(pick)) < r:
            pick = _greedy_pick(rows[0], ref, r, s)
        picks.append(pick)
    block = max(1, _TRACK_VALUES // (s * s)) if s else 1
    for lo in range(1, p, block):
        hi = min(p, lo + block)
        # near[i, b] = the first k minimising |zz[i, k] - zz[i - 1, b]|
        near = np.argmin(np.abs(zz[lo:hi, :, None] - zz[lo - 1:hi - 1, None, :]),
                         axis=1).tolist()
        for i in range(lo, hi):
            prev = picks[-1]
            nb = near[i - lo]
            pick = [nb[b] for b in prev]
            if s < r or len(set(pick)) < r:
                pick = _greedy_pick(rows[i], [rows[i - 1][b] for b in prev], r, s)
            picks.append(pick)
    if not s:
        picks = [[0] * r for _ in range(p)]
    idx[:] = picks
    return idx


def _greedy_pick(row, ref, r, s):
    """One step of :func:`_track`: the closest (root, candidate) pairs first, ties in order."""
    cand = sorted((abs(row[b] - ref[a]), a, b) for a in range(r) for b in range(s))
    used_a, used_b, pick = set(), set(), [0] * r
    for _, a, b in cand:
        if a in used_a or b in used_b:
            continue
        pick[a] = b
        used_a.add(a)
        used_b.add(b)
        if len(used_a) == min(r, s):
            break
    return pick


#: float64 values the pair tracker's look-up table may hold at once (bounds its memory, 64 MB)
_TRACK_VALUES = 8 * 2 ** 20
#: the most roots for which the pair tracker tabulates its choices (more: step by step)
_TRACK_TABLE_ROOTS = 6


def _track_pair(z, zz, z_start, off):
    """
    Follow two roots as :func:`_track` does, with the choices tabulated.

    Step i picks the pair (k, l), k != l, that minimises |z_i[k] - z_{i-1}[a]| +
    |z_i[l] - z_{i-1}[b]| for the previous pair (a, b).  That choice depends only on i and
    (a, b), so it is tabulated for every (a, b) in a few array operations and the sequential
    walk is a chain of look-ups; the same sums and the same first minimum as evaluating it
    step by step.  The table of a step has s**4 entries for s roots, so it pays only while s
    is small (measured: faster up to 5 roots, slower from 7, 7x slower at 14): with more
    roots (longer delays) each step is evaluated for its one previous pair instead (s**2
    entries).  Blocks of steps are sized to :data:`_TRACK_VALUES` (one table of 512 steps
    took 5 GB at tau/T = 32).
    """
    p, s = z.shape
    idx = np.zeros((p, 2), dtype=int)
    d0 = np.abs(zz[0] - z_start[0][0])
    d1 = np.abs(zz[0] - z_start[0][1])
    cost = np.where(off, d0[:, None] + d1[None, :], np.inf)
    a, b = (int(v) for v in np.unravel_index(np.argmin(cost), cost.shape))
    idx[0] = (a, b)
    inf_diag = np.where(off, 0.0, np.inf)
    block = _TRACK_VALUES // s ** 4
    if s > _TRACK_TABLE_ROOTS or block < 1:
        for i in range(1, p):
            dist = np.abs(zz[i][:, None] - z[i - 1][None, :])
            kl = int(np.argmin((dist[:, a][:, None] + dist[:, b][None, :]) + inf_diag))
            a, b = kl // s, kl % s
            idx[i] = (a, b)
        return idx
    for lo in range(1, p, block):
        hi = min(p, lo + block)
        # dist[i, k, m] = |zz[i, k] - z[i - 1, m]|, the same values as ref[0], ref[1] pick
        dist = np.abs(zz[lo:hi, :, None] - z[lo - 1:hi - 1, None, :])
        # total[i, a, b, k, l] = dist[i, k, a] + dist[i, l, b] (+ inf on k == l)
        da = np.transpose(dist, (0, 2, 1))[:, :, None, :, None]
        db = np.transpose(dist, (0, 2, 1))[:, None, :, None, :]
        total = (da + db) + inf_diag
        best = np.argmin(total.reshape(hi - lo, s, s, s * s), axis=-1)
        table = best.tolist()                          # plain lists: fast look-ups
        chosen = []
        for row in table:
            kl = row[a][b]
            a, b = kl // s, kl % s
            chosen.append((a, b))
        idx[lo:hi] = chosen
    return idx


def _mask(idx, s):
    mask = np.zeros((idx.shape[0], s), dtype=bool)
    np.put_along_axis(mask, idx, True, axis=1)
    return mask


def locus(cfg, samples_per_cycle, solve=eigenvalues):
    """
    Roots at each requested samples-per-cycle value, principal roots identified.

    The principal pair is followed by continuation along a dense geometric grid from
    4000 samples/cycle (where it sits next to exp(s_c T)) down to the lowest rate asked.
    ``solve(cfg, periods)`` gives the roots at the periods (default
    :func:`~compensators.loop.eigenvalues`, every period in one batched call).
    """
    n_req = np.atleast_1d(np.asarray(samples_per_cycle, dtype=float))
    if np.any(~np.isfinite(n_req)) or np.any(n_req <= 0):
        raise ValueError('samples per cycle must be positive and finite')
    lo = float(n_req.min())
    top = max(_TRACK_TOP, float(n_req.max()))
    steps = int(math.ceil(math.log(top / lo) / math.log(_TRACK_RATIO))) + 1
    grid = np.geomspace(top, lo, steps)
    all_n = np.concatenate([grid, n_req])
    order = np.argsort(-all_n, kind='stable')
    n_sorted = all_n[order]
    periods = _periods(cfg, n_sorted)
    z = solve(cfg, periods)
    sc = cfg.continuous_roots()
    if cfg.model.dynamic_law:
        raise ValueError(f'plant {cfg.model.name} has a discrete law: its roots have no '
                         'continuous counterparts to follow')
    z_start = np.exp(np.outer(periods, sc))
    idx = _track(z, z_start)
    mask = _mask(idx, z.shape[1])
    # positions of the requested points in the sorted arrays
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    sel = inv[grid.size:]
    zr, mr, pr = z[sel], mask[sel], periods[sel]
    return Locus(n=n_req, periods=pr, z=zr, s=z_to_s(zr, pr[:, None]), principal=mr,
                 tracked=idx[sel], continuous=sc)


def principal_measures(loc):
    """
    Natural frequency and damping ratio of the principal pair at each locus point.

    For the pair s1, s2: wn^2 = s1 s2 and 2 zeta wn = -(s1 + s2), which covers a
    complex pair and two real roots alike.  Returns (wn, zeta) arrays (NaN where
    the pair is not a valid second-order pair).
    """
    pairs = loc.s[loc.principal].reshape(-1, 2)      # each row's two, in column order
    return _pair_measures(pairs[:, 0], pairs[:, 1])


def _radius(cfg, n, solve=eigenvalues):
    z = solve(cfg, _periods(cfg, np.atleast_1d(n)))
    return np.nanmax(np.abs(z), axis=1)


@dataclass(frozen=True)
class StabilityLimit:
    """
    Where the loop turns unstable as the sample rate falls.

    Attributes
    ----------
    samples_per_cycle : float or None
        Samples per cycle below which the loop is unstable, as the rate falls from the
        highest rate at which it is stable (the bottom of its highest stable band); None if it
        is stable from there down to ``n_min``, or unstable at every rate of the range.
    frequency : float or None
        Oscillation (rad/s) of the root that crosses |z| = 1 there.
    unstable_above : float or None
        Samples per cycle above which the loop is unstable again, up to ``n_max`` (the top
        of its highest stable band): a loop unstable at the top of the range, whose
        continuous loop is unstable, say; None if it is stable at ``n_max``.
    frequency_above : float or None
        Oscillation (rad/s) of the root that crosses |z| = 1 at ``unstable_above``.
    stable_everywhere, unstable_everywhere : bool
        Stable at every rate from ``n_min`` to ``n_max``; unstable at every one of them.
    n_min, n_max : float
        The range searched.

    """

    samples_per_cycle: float = None
    frequency: float = None
    unstable_above: float = None
    frequency_above: float = None
    stable_everywhere: bool = False
    unstable_everywhere: bool = False
    n_min: float = N_MIN
    n_max: float = N_MAX

    @property
    def stable_at_top(self):
        """Tell whether the loop is stable at ``n_max`` (so stable from the limit up)."""
        return self.unstable_above is None and not self.unstable_everywhere

    def to_dict(self):
        """Plain dict of the fields (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class AccuracyBound:
    """
    From which sample rate on the principal roots stay accurate.

    Attributes
    ----------
    samples_per_cycle : float or None
        Smallest samples per cycle from which on the principal pair's natural frequency
        and damping ratio stay within ``tolerance`` and the loop is stable; None if that
        holds at every rate of the range, or at none.
    accurate_everywhere, inaccurate_everywhere : bool
        Accurate down to ``n_min``; inaccurate already at ``n_max``.
    wn_error, zeta_error : float or None
        The errors at the bound (relative; absolute for zeta of an undamped plant).
    tolerance, n_min, n_max : float

    """

    samples_per_cycle: float = None
    accurate_everywhere: bool = False
    inaccurate_everywhere: bool = False
    wn_error: float = None
    zeta_error: float = None
    tolerance: float = 0.10
    n_min: float = N_MIN
    n_max: float = N_MAX

    def to_dict(self):
        """Plain dict of the fields (JSON-ready)."""
        return asdict(self)


def _scan_grid(n_min, n_max):
    """Return the rates a stability scan evaluates: steps of 0.2 %, from ``n_max`` down."""
    return np.geomspace(n_max, n_min, int(math.log(n_max / n_min) / math.log(1.002)) + 2)


def _frequency(cfg, n, solve):
    """Oscillation (rad/s) of the largest root at ``n`` samples/cycle."""
    t = _periods(cfg, [n])
    z = solve(cfg, t)[0]
    return float(abs(np.angle(z[np.nanargmax(np.abs(z))])) / t[0])


def _edge(cfg, stable_n, unstable_n, tol, solve):
    """Bisect the crossing of |z| = 1 between two rates; return the rate (the midpoint)."""
    a, b = bisect(lambda n: _radius(cfg, n, solve)[0] >= 1.0, stable_n, unstable_n, tol=tol)
    return float(0.5 * (a + b))


def _limit_of(cfg, n_above, n_below, rng, solve):
    """Return the :class:`StabilityLimit` of the highest stable band's top and bottom edges."""
    out = dict(rng)
    if n_above is not None:
        out.update(unstable_above=n_above, frequency_above=_frequency(cfg, n_above, solve))
    if n_below is not None:
        out.update(samples_per_cycle=n_below, frequency=_frequency(cfg, n_below, solve))
    elif n_above is None:
        out['stable_everywhere'] = True
    return StabilityLimit(**out)


def stability_limit(cfg, n_min=N_MIN, n_max=N_MAX, tol=LIMIT_TOL, solve=eigenvalues):
    """
    Find the samples per cycle below which the loop is unstable, and the crossing frequency.

    Scans from ``n_max`` down to ``n_min`` (steps of 0.2 %) for the highest rate at which the
    loop is stable, then on for the first rate below it at which the largest nonzero root has
    |z| >= 1, and bisects each crossing to ``tol`` samples/cycle.  A loop unstable already at
    ``n_max`` is not "unstable everywhere" unless it is unstable at every rate scanned: its
    stable band's top is ``unstable_above``.  ``solve`` as for :func:`locus`.

    Returns
    -------
    StabilityLimit

    """
    rng = {'n_min': float(n_min), 'n_max': float(n_max)}
    grid = _scan_grid(n_min, n_max)
    first_stable = first_unstable = None
    for lo in range(0, grid.size, _SCAN_BLOCK):       # from the top; stop once both are found
        unstable = _radius(cfg, grid[lo:lo + _SCAN_BLOCK], solve) >= 1.0
        k0 = 0
        if first_stable is None:
            if unstable.all():
                continue
            k0 = int(np.argmin(unstable))
            first_stable = lo + k0
        after = unstable[k0:]
        if after.any():
            first_unstable = lo + k0 + int(np.argmax(after))
            break
    if first_stable is None:
        return StabilityLimit(unstable_everywhere=True, **rng)
    # unstable at grid[first_stable - 1] (if any), stable from grid[first_stable] down to
    # grid[first_unstable - 1], unstable at grid[first_unstable] (if any)
    above = below = None
    if first_stable > 0:
        above = _edge(cfg, grid[first_stable], grid[first_stable - 1], tol, solve)
    if first_unstable is not None:
        below = _edge(cfg, grid[first_unstable - 1], grid[first_unstable], tol, solve)
    return _limit_of(cfg, above, below, rng, solve)


def limit_and_bands(cfg, n_min=N_MIN, n_max=N_MAX, tol=LIMIT_TOL, solve=eigenvalues):
    """
    Return :func:`stability_limit` and :func:`unstable_bands` of one scan of the range.

    The same rates and the same bisections as each of them (so the same numbers), the range
    evaluated once: ``(StabilityLimit, bands)``.
    """
    rng = {'n_min': float(n_min), 'n_max': float(n_max)}
    bands = unstable_bands(cfg, n_min, n_max, tol, solve)
    if bands == [(float(n_min), float(n_max))]:
        return StabilityLimit(unstable_everywhere=True, **rng), bands
    rest = list(bands)
    above = rest.pop(0)[0] if rest and rest[0][1] == float(n_max) else None
    below = rest[0][1] if rest else None
    return _limit_of(cfg, above, below, rng, solve), bands


def unstable_bands(cfg, n_min=N_MIN, n_max=N_MAX, tol=LIMIT_TOL, solve=eigenvalues):
    """
    Return every band of samples per cycle in which the loop is unstable, highest first.

    :func:`stability_limit` gives the top of the first band below the highest stable rate
    only; below it a loop can be stable again (a delayed loop sampled so slowly that the
    sample-and-hold itself damps it) and unstable once more, and above it unstable again.
    The whole range is scanned on the same grid (steps of 0.2 %), and each edge bisected to
    ``tol`` samples/cycle.

    Returns
    -------
    list of (float, float)
        ``(low, high)``: unstable for low < n < high; ``high`` is ``n_max`` for a loop
        unstable already there, ``low`` is ``n_min`` for a band that reaches the bottom.

    """
    grid = _scan_grid(n_min, n_max)
    unstable = np.concatenate([_radius(cfg, grid[k:k + _SCAN_BLOCK], solve) >= 1.0
                               for k in range(0, grid.size, _SCAN_BLOCK)])
    bands, high = [], (float(n_max) if unstable[0] else None)
    for k in range(1, grid.size):
        if unstable[k] and not unstable[k - 1]:
            high = _edge(cfg, grid[k - 1], grid[k], tol, solve)
        elif unstable[k - 1] and not unstable[k]:
            bands.append((_edge(cfg, grid[k], grid[k - 1], tol, solve), high))
            high = None
    if high is not None:
        bands.append((float(n_min), high))
    return bands


def stable_bands(bands, n_min=N_MIN, n_max=N_MAX):
    """
    Return the bands between :func:`unstable_bands` ``bands``: where the loop is stable.

    Returns
    -------
    list of (float, float)
        ``(low, high)``, highest first; together with ``bands`` they tile ``n_min .. n_max``.

    """
    out, top = [], float(n_max)
    for lo, hi in bands:
        if hi < top:
            out.append((hi, top))
        top = lo
    if top > n_min:
        out.append((float(n_min), top))
    return out


def accuracy_bound(cfg, tolerance=0.10, n_min=N_MIN, n_max=N_MAX, solve=eigenvalues):
    """
    Find the smallest samples per cycle from which on the principal roots stay accurate.

    Accurate means: the principal pair's natural frequency and damping ratio are each
    within ``tolerance`` (relative) of the continuous ones and no root is unstable.
    (For an undamped plant the damping ratio must stay within ``tolerance/10`` absolute.)

    Returns
    -------
    AccuracyBound

    """
    rng = {'tolerance': float(tolerance), 'n_min': float(n_min), 'n_max': float(n_max)}
    grid = np.geomspace(n_max, n_min, int(math.log(n_max / n_min) / math.log(1.001)) + 2)
    loc = locus(cfg, grid, solve)
    wn_err, z_err, score = accuracy_scores(cfg, loc, tolerance)
    bad = score > 1.0
    if not bad.any():
        return AccuracyBound(accurate_everywhere=True, **rng)
    i = int(np.argmax(bad))
    if i == 0:
        return AccuracyBound(inaccurate_everywhere=True, **rng)
    # interpolate the crossing of score = 1 between grid[i] (bad) and grid[i-1] (good)
    s_lo, s_hi = score[i], score[i - 1]
    if np.isfinite(s_lo) and s_lo != s_hi:
        frac = (1.0 - s_hi) / (s_lo - s_hi)
        n_b = grid[i - 1] + frac * (grid[i] - grid[i - 1])
    else:
        n_b = grid[i - 1]
    return AccuracyBound(samples_per_cycle=float(n_b), wn_error=float(wn_err[i - 1]),
                         zeta_error=float(z_err[i - 1]), **rng)


def _modes(sc):
    """
    Group the continuous roots into modes: [(kind, indices)], kind 'pair' or 'real'.

    Complex roots pair with their conjugates; the accuracy of a plant with oscillatory modes
    is judged on those (its fast real roots, an actuator lag, say, are left out); a plant
    without any is judged on its real roots.
    """
    used, modes = set(), []
    for i, v in enumerate(sc):
        if i in used or v.imag <= 0 or abs(v.imag) <= 1e-12 * max(1.0, abs(v)):
            continue
        j = min((k for k in range(len(sc)) if k != i and k not in used),
                key=lambda k: abs(sc[k] - np.conj(v)))
        used.update((i, j))
        modes.append(('pair', (i, j)))
    if not modes:
        modes = [('real', (i,)) for i in range(len(sc))]
    return modes


def _pair_measures(s1, s2):
    """Natural frequency and damping ratio of a root pair: wn^2 = s1 s2, 2 zeta wn = -(s1+s2)."""
    prod, ssum = (s1 * s2).real, (s1 + s2).real
    with np.errstate(invalid='ignore', divide='ignore'):
        wn = np.where(prod > 0, np.sqrt(np.abs(prod)), np.nan)
        zeta = -ssum / (2.0 * wn)
    return wn, zeta


def _mode_errors(wn, zeta, wn_c, zeta_c, tolerance):
    """(wn error, zeta error, normalised score) of one mode against its continuous values."""
    wn_err = np.abs(wn / wn_c - 1.0)
    if zeta_c > 0:
        z_err, z_tol = np.abs(zeta / zeta_c - 1.0), tolerance
    else:
        z_err, z_tol = np.abs(zeta - zeta_c), tolerance / 10.0
    return wn_err, z_err, np.fmax(wn_err / tolerance, z_err / z_tol)


def accuracy_scores(cfg, loc, tolerance):
    """
    Errors of the principal roots at each locus point: (wn error, zeta error, score).

    The pitch plant: its principal pair's natural frequency and damping ratio against the
    continuous ones.  Another plant: every oscillatory mode the same way (a plant without
    one: each real root's relative error), the worst mode counting.  ``score`` <= 1 is
    accurate (np.inf where unstable or undefined); errors are relative, for an undamped mode
    the damping ratio's absolute error against ``tolerance / 10``.
    """
    if cfg.is_pitch:
        wn, zeta = principal_measures(loc)
        errs = [_mode_errors(wn, zeta, cfg.wn, cfg.zeta, tolerance)]
    else:
        sc = loc.continuous
        s_tr = np.take_along_axis(loc.s, loc.tracked, axis=1)
        errs = []
        for kind, ii in _modes(sc):
            c = sc[ii[0]]
            if kind == 'pair':
                wn, zeta = _pair_measures(s_tr[:, ii[0]], s_tr[:, ii[1]])
                errs.append(_mode_errors(wn, zeta, abs(c), -c.real / abs(c), tolerance))
            else:
                e = np.abs(s_tr[:, ii[0]] / c - 1.0)
                errs.append((e, np.zeros_like(e), e / tolerance))
    wn_err, z_err, per_mode = (np.array(v).T for v in zip(*errs))
    per_mode = np.where(np.isnan(per_mode), np.inf, per_mode)
    rows = np.arange(per_mode.shape[0])
    worst = np.argmax(per_mode, axis=1)
    score = np.fmax(per_mode[rows, worst], np.where(loc.spectral_radius >= 1.0, np.inf, 0.0))
    return wn_err[rows, worst], z_err[rows, worst], score


@dataclass(frozen=True)
class Roots:
    """
    Nonzero closed-loop roots at one sample period.

    Attributes
    ----------
    z, s : ndarray of complex
        Roots in the z-plane and s = ln(z)/T, sorted by decreasing |z|.
    principal : ndarray of bool
        True for the two roots that continue the continuous roots as T -> 0.
    period : float

    """

    z: np.ndarray
    s: np.ndarray
    principal: np.ndarray
    period: float

    @property
    def spectral_radius(self):
        return float(np.max(np.abs(self.z))) if self.z.size else 0.0

    @property
    def stable(self):
        return self.spectral_radius < 1.0

    def to_dict(self):
        """Roots as [re, im] pairs with |z|, principal flags and stability (JSON-ready)."""
        return {'z': complex_pairs(self.z), 's': complex_pairs(self.s),
                'principal': [bool(b) for b in self.principal],
                'abs_z': [float(abs(v)) for v in self.z], 'stable': bool(self.stable),
                'spectral_radius': self.spectral_radius, 'period': float(self.period)}


def spectral_radius(cfg):
    """
    Return the largest |z| of the loop at ``cfg.period`` (0.0 for a loop without roots).

    The same number as ``roots(cfg).spectral_radius`` without the continuation that marks
    the principal roots (a dense grid of rates): what a scan of many designs needs.
    """
    z = eigenvalues(cfg, np.array([cfg.period]))[0]
    z = z[~np.isnan(z)]
    return float(np.max(np.abs(z))) if z.size else 0.0


def roots(cfg):
    """
    Nonzero roots of the loop at ``cfg.period``, principal ones marked by continuation.

    A plant with a discrete law has no continuous loop to continue from: its roots are the
    loop matrix's, none marked principal.
    """
    if cfg.model.dynamic_law:
        z = eigenvalues(cfg, np.array([cfg.period]))[0]
        z = z[~np.isnan(z)]
        z = z[np.argsort(-np.abs(z), kind='stable')]
        return Roots(z=z, s=z_to_s(z, cfg.period), principal=np.zeros(z.size, dtype=bool),
                     period=cfg.period)
    loc = locus(cfg, [cfg.samples_per_cycle])
    z = loc.z[0]
    keep = ~np.isnan(z)
    z, pr = z[keep], loc.principal[0][keep]
    order = np.argsort(-np.abs(z), kind='stable')
    z, pr = z[order], pr[order]
    return Roots(z=z, s=z_to_s(z, cfg.period), principal=pr, period=cfg.period)


#: the largest extra delay (in sample periods) a delay margin searches
MAX_EXTRA_DELAY = 20.0


@dataclass(frozen=True)
class DelayMargin:
    """
    How much delay a loop takes on top of its own before it turns unstable.

    Attributes
    ----------
    extra_delay_over_t : float or None
        The smallest extra delay (sample periods, on top of tau) at which the loop, its
        compensator kept as designed for tau, has a root with |z| >= 1; 0.0 when it is
        unstable already; None when no extra delay up to ``max_extra`` destabilises it.
    extra_delay_s : float or None
        The same in seconds.
    frequency : float or None
        Oscillation (rad/s) of the root that crosses |z| = 1 there.
    nominal_stable : bool
    max_extra : float
        The range searched (sample periods).

    """

    extra_delay_over_t: float = None
    extra_delay_s: float = None
    frequency: float = None
    nominal_stable: bool = True
    max_extra: float = MAX_EXTRA_DELAY

    def to_dict(self):
        """Plain dict of the fields (JSON-ready)."""
        return asdict(self)


def delay_margin(cfg, max_extra=MAX_EXTRA_DELAY, step=0.02, tol=1e-5):
    """
    Find the extra delay that makes the loop unstable, its design kept for the nominal delay.

    The delay is tau + x T with any fractional x (the exact model splits it into whole and
    fractional periods); the compensator's taps or lead stay those designed for tau
    (:meth:`~compensators.loopconfig.LoopConfig.with_design_pinned`).  Scans x upwards in
    ``step`` and bisects the first crossing to ``tol`` periods.

    Returns
    -------
    DelayMargin

    """
    def radius(x):
        z = eigenvalues(cfg.with_design_pinned(cfg.tau_over_t + x), np.array([cfg.period]))[0]
        z = z[~np.isnan(z)]
        return (float(np.max(np.abs(z))) if z.size else 0.0), z

    if radius(0.0)[0] >= 1.0:
        return DelayMargin(extra_delay_over_t=0.0, extra_delay_s=0.0, nominal_stable=False,
                           max_extra=float(max_extra))
    lo = 0.0
    hi = None
    for x in np.arange(step, max_extra + step / 2, step):
        if radius(float(x))[0] >= 1.0:
            hi = float(x)
            break
        lo = float(x)
    if hi is None:
        return DelayMargin(max_extra=float(max_extra))
    lo, hi = bisect(lambda x: radius(x)[0] >= 1.0, lo, hi, tol=tol)
    x = 0.5 * (lo + hi)
    _, z = radius(hi)
    zc = z[int(np.argmax(np.abs(z)))]
    return DelayMargin(extra_delay_over_t=x, extra_delay_s=x * cfg.period,
                       frequency=float(abs(np.angle(zc)) / cfg.period),
                       max_extra=float(max_extra))
