"""
The stability guard's judgement, sample by sample (no ROS: the node feeds it messages).

For every digital sample the guard estimates the realised period and delay over a window,
evaluates the exact z-plane model (:mod:`compensators.loop`) at the current scheduled gains
and realised timing, and identifies the loop's modes from a sliding window of the sampled
signals (:mod:`compensators.identify`).  Its level:

* ``ALARM``: the model's largest root has |z| >= 1, or, in ``persist`` windows in a row, an
  identified mode has |z| >= 1 + ``growth_tolerance`` and the window's fit is trusted
  (relative residual below ``max_residual``; a window over a gain change fits worse, so it
  is not trusted);
* ``WARN``: the margin (samples per cycle now over the stability limit at the current gains
  and timing) is below ``warn_margin``, or a trusted identified mode that the model does not
  have (no model root within ``match_tolerance`` of it, relative in s) is growing or nearly
  undamped (damping ratio below ``undamped_zeta``);
* ``OK`` otherwise.

A lightly damped principal pair at a high sample rate has |z| close to 1 legitimately; the
criteria never use |z| alone below 1.

A window that cannot be identified is judged by the model alone, and the report says why
(``identification``): the loop changed within it (the gains, the scheduled delay, the law or
the design in use differ between its samples, or a design changed within the bumpless
transition before it: a time-varying window is no sum of fixed modes, and its fit may find
any |z|), the excitation drives the loop within it (a forced response is no sum of the loop's
modes: the fit finds the excitation's), or it is too small against its own rounding (its
largest value below :data:`ROUNDING_FLOOR` of the largest the run has had: what is left is
rounding and noise).

With a fallback policy (a table of compensators,
:attr:`~compensators.runconfig.RunConfig.compensators`) the first ALARM also names a law to
switch to (``switch_to``): the fallback given, or for ``auto`` the untried law with the
largest margin at the current gains and timing (the smaller largest |z| on a tie) if the
model says it is stable.  The verdicts repeat the choice until an output computed by the new
law arrives; from then on the model is the new law's, and the identification window starts
again after the switch's transient.  ``auto`` may switch again
on a later ALARM, never back to a law it has left.

The model is always the design in use: a law keeps the taps or lead it was designed with
for the nominal delay, whatever the realised delay (the computer does not re-design it), and
an adaptive computer's outputs carry the advance that computed them
(:mod:`compensators.adapt`), which the model then takes.  A lockstep guard's nominal delay
follows a tau schedule.
"""

from dataclasses import asdict, dataclass, field
import math

import numpy as np

from .adapt import adaptable, with_advance
from .ats import AtsEstimator
from .identify import fit_residual, IdentificationError, identify_modes, scaled_channels
from .loop import eigenvalues
from .params import param
from .sim import BUMPLESS_SAMPLES, outputs_of, simulate

__all__ = ['GuardReport', 'GuardSettings', 'LEVELS', 'rank_fallbacks', 'ROUNDING_FLOOR',
           'simulate_guarded', 'StabilityGuard', 'TIMING_BIN', 'LIMIT_BIN']

#: guard levels, in increasing severity
LEVELS = ('OK', 'WARN', 'ALARM')
#: the largest delay a loop model takes (tau/T): a realised delay beyond it is judged there
TAU_OVER_T_MAX = param('tau_over_t').hi
#: the margin grid spans the current rate divided and multiplied by this
_MARGIN_SPAN = 4.0
_MARGIN_POINTS = 41
#: realised period and delay within this (relative) of the last evaluation reuse the model's
#: roots: far inside the window mean's own standard error under wall-clock jitter
TIMING_BIN = 2e-3
#: tau/T within this (relative) of the last evaluation reuses the stability limit (the margin
#: moves by about as much, comparable to the margin grid's own 0.4 %)
LIMIT_BIN = 5e-3
#: a window whose largest value is below this share of the largest the run has had is not
#: identified: what is left of the loop's response there is at its rounding's level
ROUNDING_FLOOR = 1e-12


@dataclass(frozen=True)
class GuardSettings:
    """
    What the guard looks at and when it warns.

    Attributes
    ----------
    window : int
        Samples in the timing and identification windows.
    warn_margin : float
        WARN when samples per cycle over the stability limit falls below this.
    max_residual : float
        An identification is trusted when its relative fit residual is below this.
    undamped_zeta : float
        An unexpected identified mode with a damping ratio below this is a WARN.
    match_tolerance : float
        An identified mode within this (relative, in s) of a model root is expected.
    noise_floor : float
        Relative singular-value floor of the identification (rounding for lockstep runs,
        timing jitter for wall runs).
    growth_tolerance : float
        An identified mode is growing when |z| >= 1 + this.
    persist : int
        Identified growth must be seen in this many windows in a row for an ALARM.

    """

    window: int = 32
    warn_margin: float = 1.15
    max_residual: float = 1e-6
    undamped_zeta: float = 0.05
    match_tolerance: float = 0.10
    noise_floor: float = 1e-8
    growth_tolerance: float = 1e-6
    persist: int = 3

    @classmethod
    def for_clock(cls, clock, **kw):
        """Return settings for a lockstep run (exact to rounding) or a wall run (jitter)."""
        if clock == 'wall':
            kw = dict({'max_residual': 2e-2, 'noise_floor': 3e-3, 'growth_tolerance': 0.01}, **kw)
        return cls(**kw)

    def __post_init__(self):
        if not 12 <= int(self.window) <= 1000:
            raise ValueError(f'guard window must be 12..1000 samples, got {self.window!r}')
        if not 1.0 <= float(self.warn_margin) <= 100.0:
            raise ValueError(f'warn margin must be 1..100, got {self.warn_margin!r}')


@dataclass(frozen=True)
class GuardReport:
    """
    The guard's verdict on one sample (``to_dict()`` for messages and recordings).

    ``identification`` says why the window was not identified where it could not be (the
    verdict is then the model's alone); None where it was, or before a full window.
    """

    j: int
    t: float
    level: str
    mq: float
    ma: float
    period: float
    period_spread: float
    delay: float
    delay_spread: float
    delay_min: float
    delay_max: float
    samples_per_cycle: float
    predicted_radius: float
    margin: float
    identified_radius: float = None
    residual: float = None
    reasons: tuple = field(default_factory=tuple)
    compensator: int = 0
    switch_to: int = None
    advance: float = None
    delay_se: float = 0.0
    identification: str = None

    def to_dict(self):
        """Plain dict (JSON-ready; ``reasons`` as a list)."""
        d = asdict(self)
        d['reasons'] = list(self.reasons)
        return d


class StabilityGuard:
    """
    Sample-by-sample judgement of one loop.

    Parameters
    ----------
    loop : LoopConfig
        The configured loop (gains and their schedule, compensator, nominal timing).
    settings : GuardSettings, optional
    nominal_timing : bool
        Use (and report) the configured period and delay instead of the realised ones
        (lockstep runs, whose timing is exact by construction: the applied messages then
        change nothing, so the verdicts do not depend on when they arrive).
    compensators : sequence of Compensator, optional
        The run's compensator table (the configured one first); more than one entry means a
        fallback policy.
    auto : bool
        The fallback is chosen by the model (``fallback:auto``).

    """

    def __init__(self, loop, settings=None, nominal_timing=False, compensators=None,
                 auto=False):
        self.base = loop
        self.table = tuple(compensators) if compensators else (loop.compensator,)
        self._loops = {0: loop}
        self.active = 0
        self.pending = None      # the law chosen, until an output computed by it arrives
        self.tried = {0}
        self.auto = bool(auto)
        self.id_floor = 0        # identification windows start here (after a switch)
        self.settings = settings or GuardSettings()
        self.nominal = nominal_timing
        self.samples = {}        # j -> (t_sample, the sampled state..., m)
        self.applied = {}        # j -> t_applied
        self.growing = 0         # trusted windows in a row with an identified |z| >= 1
        self._cache = {}         # (law, gains) -> (timing, the model's roots there)
        self._limits = {}        # (law, gains) -> (tau/T, rate, stability limit there)
        self._floor = {}         # per store: the lowest index not yet dropped
        self.adaptive = adaptable(loop.compensator)
        # ATS: the guard follows the computer's fit with a replica fed the same samples (the
        # fit is deterministic), so it judges the loop of the taps in use at each sample
        self.ats = (AtsEstimator(loop.compensator.ats, loop.period)
                    if loop.compensator.preset == 'ats' else None)
        self._ats_hist = np.zeros(3)
        self._ats_j = None
        self._loop_at = {}       # j -> what the loop was at sample j (law, gains, delay, design)
        self._peak = 0.0         # the largest sampled value so far

    def _follow_ats(self, j, x, m, law):
        """Return the ATS taps in use at sample ``j`` and feed the replica (None: not ATS)."""
        if self.ats is None or law != 0:
            return None
        if self._ats_j is not None and j <= self._ats_j:
            return None                       # sent again: the replica has it
        self._ats_j = j
        taps = self.ats.taps
        self._ats_hist = np.roll(self._ats_hist, 1)
        self._ats_hist[0] = m
        y = float(np.asarray(taps) @ self._ats_hist)
        seen = outputs_of(self.base.model, tuple(float(v) for v in x))
        if self.base.rig is not None:       # what the computer read: through the rig's sensors
            seen = self.base.rig.measure(j, seen)
        measured = float(seen[0])
        self.ats.note(m, measured, y)
        return tuple(float(v) for v in taps)

    def warm_up(self):
        """
        Run every numeric path once on a synthetic response, apart from this guard's state.

        The first calls of numpy's linear algebra cost tens of milliseconds; a live guard
        pays that before the run instead of on its first samples.
        """
        spare = StabilityGuard(self.base, self.settings, nominal_timing=self.nominal,
                               compensators=self.table, auto=self.auto)
        per = self.base.period
        z = 0.97 * np.exp(1j * 2.0 * math.pi / max(self.base.samples_per_cycle, 3.0))
        n = self.base.model.n
        for j in range(self.settings.window + 2):
            v = z ** j
            spare.add_applied(j, j * per + self.base.tau)
            x = [v.imag, v.real] + [(v * (0.5 + 0.1 * i)).real for i in range(n - 2)]
            spare.add_state(j, j * per, x, -v.real)

    @property
    def loop(self):
        """Return the loop as it runs now (the law in use)."""
        return self._loop(self.active)

    def _loop(self, i):
        if i not in self._loops:
            self._loops[i] = self.base.with_compensator(self.table[i])
        return self._loops[i]

    def add_applied(self, j, t_applied):
        """Note the instant the plant applied output ``j``."""
        self.applied[int(j)] = float(t_applied)
        self._trim(self.applied, int(j))

    def _trim(self, store, j):
        # drop what fell out of reach (4 windows back), without sorting on every message
        floor = self._floor.get(id(store), 0)
        for k in range(floor, j - 4 * self.settings.window + 1):
            store.pop(k, None)
        self._floor[id(store)] = max(floor, j - 4 * self.settings.window + 1)

    def timing(self, j):
        """Realised (period, spread, delay, spread, min, max) over the window ending at ``j``."""
        w = self.settings.window
        ks = [k for k in range(j - w, j + 1) if k in self.samples]
        t = np.array([self.samples[k][0] for k in ks])
        per = np.diff(t) / np.maximum(np.diff(ks), 1) if t.size > 1 else np.array([])
        dl = np.array([self.applied[k] - self.samples[k][0] for k in ks if k in self.applied])
        loop = self.loop
        p = (float(per.mean()), float(per.std())) if per.size else (loop.period, 0.0)
        d = ((float(dl.mean()), float(dl.std()), float(dl.min()), float(dl.max())) if dl.size
             else (loop.tau, 0.0, loop.tau, loop.tau))
        return p + d

    def model(self, t, period, delay, law=None, advance=None):
        """
        Return the loop at time ``t``'s gains with the given timing (the model there).

        The compensator keeps its design (:meth:`LoopConfig.with_design_pinned`); the
        configured law at ``advance`` if given (an adaptive computer's design in use).
        """
        i = self.active if law is None else law
        if isinstance(advance, tuple) and i == 0:          # ATS: its taps in use
            now = self.base.held_gains(t).replace(
                compensator='coeffs:' + ','.join(repr(c) for c in advance))
        elif advance is not None and i == 0 and self.adaptive:
            now = with_advance(self.base.held_gains(t), advance)
        else:
            now = self._loop(i).at(t)
        if period == now.period and delay == now.tau:
            return now
        return now.with_design_pinned(delay / period, period)

    def note_sample(self, j, t_sample, x, m, law=None, advance=None):
        """
        Keep sample ``j`` for the timing and identification windows, without a verdict.

        ``law`` and ``advance`` as for :meth:`add_state` (None: the law in use, and a design
        not known, which no window is then refused for).
        """
        j = int(j)
        law = self.active if law is None else int(law)
        taps = self._follow_ats(j, x, float(m), law)
        self._keep(j, t_sample, x, m, law, taps if taps is not None else advance)

    def _keep(self, j, t_sample, x, m, law, design):
        """Store sample ``j`` and what the loop was then (for the identification's checks)."""
        self.samples[j] = (float(t_sample),) + tuple(float(v) for v in x) + (float(m),)
        self._trim(self.samples, j)
        t = float(t_sample)
        self._loop_at[j] = (law, self.base.gains_at(t), self.base.tau_over_t_at(t), design,
                            self.base.excitation_at(t) != 0.0)
        self._trim(self._loop_at, j)
        self._peak = max(self._peak, max((abs(float(v)) for v in x), default=0.0))

    def add_sample(self, j, t_sample, q, alpha, m, law=0):
        """Take sample ``j`` of the pitch plant, (Q, alpha): :meth:`add_state`."""
        return self.add_state(j, t_sample, (q, alpha), m, law)

    def add_state(self, j, t_sample, x, m, law=0, advance=None):
        """
        Take sample ``j`` (the sampled state ``x`` and the computed ``m``), return the report.

        ``law`` is the index in the compensator table of the law that computed it and
        ``advance`` its design advance (an adaptive computer's; None: as configured).  The
        report is a :class:`GuardReport`.
        """
        st = self.settings
        j = int(j)
        law = int(law)
        if law != self.active:
            if not 0 <= law < len(self.table):
                raise ValueError(f'sample {j} names compensator {law}, which the run does not '
                                 f'have (it has {len(self.table)})')
            self.active = law
            self.tried.add(law)
            if self.pending == law:
                self.pending = None
            self.id_floor = j + BUMPLESS_SAMPLES
            self.growing = 0
        if advance is not None and not (self.adaptive and law == 0):
            advance = None
        taps = self._follow_ats(j, x, float(m), law)
        if taps is not None:
            advance = taps                    # the model of the taps in use
        self._keep(j, t_sample, x, m, law, advance)
        if self.nominal:          # exact by construction (and the same every time)
            per = self.loop.period
            dl = self.base.tau_over_t_at(float(t_sample)) * per
            per_sd, dl_sd, dl_lo, dl_hi = 0.0, 0.0, dl, dl
        else:
            per, per_sd, dl, dl_sd, dl_lo, dl_hi = self.timing(j)
        # re-evaluate the model only when the timing moved by more than half the standard
        # error of its own estimate (the window mean's), and never by less than the bins
        se = 0.5 * max(per_sd / per, dl_sd / max(dl, 1e-300)) / math.sqrt(st.window)
        # a stalled machine may realise more delay than any loop model takes: judged at the
        # largest (where every loop this guard watches has long gone unstable), and said
        dl_model = min(dl, TAU_OVER_T_MAX * per)
        cfg, z_now, radius, margin = self._model_now(t_sample, per, dl_model, tol=se,
                                                     advance=advance)
        n_now = cfg.samples_per_cycle
        reasons = []
        level = 0
        if dl_model < dl:
            level = 2
            reasons.append(f'realised delay {dl / per:.4g} T beyond the model range '
                           f'({TAU_OVER_T_MAX:g} T): judged at {TAU_OVER_T_MAX:g} T')
        if radius >= 1.0:
            level = 2
            reasons.append(f'model: largest |z| = {radius:.4f} >= 1')
        if margin < st.warn_margin:
            level = max(level, 1)
            reasons.append(f'margin {margin:.3f} < {st.warn_margin:g}')
        unfit = self._unidentifiable(j)
        id_radius, resid = (None, None) if unfit else self._identify(j, per, z_now, reasons)
        trusted = id_radius is not None and resid <= st.max_residual
        grows = trusted and id_radius >= 1.0 + st.growth_tolerance
        self.growing = self.growing + 1 if grows else 0
        if self.growing >= st.persist:
            level = 2
        elif trusted and any(r.startswith('identified') for r in reasons):
            level = max(level, 1)
        if level == 2 and self.pending is None and len(self.table) > 1:
            self.pending = self._choose(t_sample, per, dl_model, reasons)
        pitch = cfg.is_pitch                # other plants have no M_Q, M_alpha: 0 in the report
        return GuardReport(j=j, t=float(t_sample), level=LEVELS[level],
                           mq=cfg.mq if pitch else 0.0, ma=cfg.ma if pitch else 0.0,
                           period=per, period_spread=per_sd, delay=dl, delay_spread=dl_sd,
                           delay_min=dl_lo, delay_max=dl_hi, samples_per_cycle=n_now,
                           predicted_radius=radius, margin=margin, identified_radius=id_radius,
                           residual=resid, reasons=tuple(reasons), compensator=self.active,
                           switch_to=self.pending, advance=_ats_advance(advance),
                           delay_se=dl_sd / math.sqrt(st.window),
                           identification=None if unfit is None else
                           f'not identified ({unfit}): judged by the model')

    def _choose(self, t, period, delay, reasons):
        """Return the law to fall back to now (None: none left, or for auto none stable)."""
        left = [i for i in range(len(self.table)) if i not in self.tried]
        if not left:
            return None
        if not self.auto:
            reasons.append(f'fallback to {self.table[left[0]].spec}')
            return left[0]
        ranked = rank_fallbacks([(i, self._model_now(t, period, delay, i)) for i in left])
        best, (_, _, radius, margin) = ranked[0]
        if radius >= 1.0:
            reasons.append('fallback: no untried compensator is stable here')
            return None
        reasons.append(f'fallback to {self.table[best].spec} (margin {margin:.3f}, largest '
                       f'|z| {radius:.4f})')
        return best

    def _model_now(self, t, period, delay, law=None, tol=0.0, advance=None):
        """
        Return (loop, roots, largest |z|, margin) at time ``t``'s gains and this timing.

        The roots are evaluated again when the realised period or delay has moved by more
        than :data:`TIMING_BIN` or ``tol`` (relative) since they were last evaluated at the
        same gains and law.  The margin is samples per cycle now over the stability limit, and
        the limit (in samples per cycle) depends on the gains and tau/T only: it is evaluated
        again when tau/T has moved by more than :data:`LIMIT_BIN` or ``tol``, or the rate by
        more than a factor 1.5, so period jitter alone never re-evaluates it.  (A lockstep
        guard's timing is nominal: its roots are reused only at the same timing.)
        """
        law = self.active if law is None else law
        mq, ma = self.base.gains_at(t)
        ratio = max(delay, 0.0) / period
        key = (law, mq, ma, advance if law == 0 else None)
        hit = self._cache.get(key)
        # nominal (lockstep) timing is exact: a delay that follows a schedule is evaluated
        # afresh at every sample it moves, so the verdict is the model's at that very sample
        tol_now = 0.0 if self.nominal else max(TIMING_BIN, tol)
        if hit is None or not (_near(period, hit[0], tol_now) and
                               _near(delay, hit[1], tol_now)):
            cfg = self.model(t, period, delay, law, advance if law == 0 else None)
            z = eigenvalues(cfg, np.array([period]))[0]
            z = z[~np.isnan(z)]
            hit = (period, delay, cfg, z, float(np.max(np.abs(z))) if z.size else 0.0)
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = hit
        _, _, cfg, z_now, radius = hit
        return cfg, z_now, radius, self._margin_at(key, ratio, cfg, max(LIMIT_BIN, tol))

    def _margin_at(self, key, ratio, cfg, tol):
        n_now = cfg.samples_per_cycle
        lim = self._limits.get(key)
        if lim is None or not (_near(ratio, lim[0], tol) and
                               lim[1] / 1.5 <= n_now <= lim[1] * 1.5):
            grid = n_now * np.geomspace(1.0 / _MARGIN_SPAN, _MARGIN_SPAN, _MARGIN_POINTS)
            z_all = eigenvalues(cfg, 2.0 * math.pi / (cfg.wn * grid))
            lim = (ratio, n_now, _limit(grid, np.nanmax(np.abs(z_all), axis=1)))
            if len(self._limits) > 4096:
                self._limits.clear()
            self._limits[key] = lim
        n_lim = lim[2]
        if n_lim == 0.0:
            return _MARGIN_SPAN                # stable over the whole grid: at least this
        if math.isinf(n_lim):
            return 1.0 / _MARGIN_SPAN          # unstable even at the top of the grid
        return float(n_now / n_lim)

    def _unidentifiable(self, j):
        """
        Return why the window ending at ``j`` cannot be identified (None: it can be).

        The loop changed within it (gains, scheduled delay, law or design; a law's or
        design's change also within the bumpless transition before the window), the
        excitation was not zero at one of its samples (the state after it then depends on
        it), or its values are too small against their own rounding (:data:`ROUNDING_FLOOR`).
        """
        w = self.settings.window
        ks = range(j - w + 1, j + 1)
        if ks[0] < self.id_floor or any(k not in self.samples for k in ks):
            return None                       # no window yet: nothing to say
        here = [self._loop_at.get(k) for k in ks]
        if any(h is None for h in here):
            return None
        changed = []
        if len({h[1] for h in here}) > 1:
            changed.append('gains')
        if len({h[2] for h in here}) > 1:
            changed.append('delay')
        back = [self._loop_at.get(k) for k in range(ks[0] - BUMPLESS_SAMPLES, ks[0])]
        laws = {h[0] for h in here + back if h is not None}
        designs = {h[3] for h in here + back if h is not None and h[3] is not None}
        if len(laws) > 1:
            changed.append('law')
        if len(designs) > 1:
            changed.append('design')
        if changed:
            return f'the {", ".join(changed)} changed within the window'
        if any(h[4] for h in here):
            return 'the excitation drives the loop within the window (no free response)'
        big = max(abs(v) for k in ks for v in self.samples[k][1:-1])
        if big <= ROUNDING_FLOOR * self._peak:
            return (f'too small against its rounding: {big:.3g}, {big / self._peak:.2g} of '
                    'the largest value of the run')
        return None

    def _identify(self, j, period, z_model, reasons):
        st = self.settings
        ks = list(range(j - st.window + 1, j + 1))
        if ks[0] < self.id_floor or any(k not in self.samples for k in ks):
            return None, None
        sig = np.array([self.samples[k][1:] for k in ks])
        if not self.base.is_pitch:            # states of other units weigh alike
            sig = scaled_channels(sig)
        try:
            z, _ = identify_modes(sig, rel_tol=st.noise_floor)
        except IdentificationError:
            return None, None
        resid = fit_residual(sig, z)
        rad = float(np.max(np.abs(z))) if z.size else None
        if rad is None or resid > st.max_residual:
            return rad, resid
        s_model = np.log(z_model.astype(complex)) / period
        for zi in z:
            if abs(zi) == 0:
                continue
            si = np.log(complex(zi)) / period
            expected = s_model.size and np.min(np.abs(s_model - si)) <= (
                st.match_tolerance * max(abs(si), 1e-12))
            zeta = -si.real / abs(si) if abs(si) > 0 else 0.0
            if abs(zi) >= 1.0 + st.growth_tolerance:
                reasons.append(f'identified mode |z| = {abs(zi):.4f} growing')
            elif not expected and zeta < st.undamped_zeta:
                reasons.append(f'identified unexpected mode |z| = {abs(zi):.4f}, '
                               f'damping {zeta:.3f}')
        return rad, resid


def simulate_guarded(run, n_samples=None, settings=None):
    """
    Run the reference simulation with the guard in the loop, as a lockstep guarded run does.

    The verdict on sample j is in before sample j + 1 (nominal timing), and a fallback's
    choice takes effect at sample j + 1.

    Parameters
    ----------
    run : RunConfig
        The run (its loop, guard policy, compensator table, overload limit).
    n_samples : int, optional
        Samples to take (default: the run's).
    settings : GuardSettings, optional
        The guard's settings (default: those of a lockstep run).

    Returns
    -------
    (Trajectory, list of GuardReport)

    """
    policy = run.guard_policy
    guard = StabilityGuard(run.loop, settings or GuardSettings.for_clock('lockstep'),
                           nominal_timing=True, compensators=run.compensators,
                           auto=policy is not None and policy.auto)
    reports = []

    adaptive = run.adaptation.active

    def judge(j, t, x, m, law, advance):
        r = guard.add_state(j, t, x, m, law, advance if adaptive else None)
        reports.append(r)
        return r.switch_to

    tr = simulate(run.loop, run.n_samples if n_samples is None else n_samples,
                  overload=run.overload, compensators=run.compensators, on_sample=judge,
                  adapt=run.adaptation)
    return tr, reports


def rank_fallbacks(evaluated):
    """
    Order candidate laws best first: the largest margin, then the smaller largest |z|.

    ``evaluated`` holds (index, (loop, roots, largest |z|, margin)) pairs; the order among
    exact ties is the given one.
    """
    return sorted(evaluated, key=lambda e: (-e[1][3], e[1][2]))


def _near(x, ref, tol):
    """Tell whether ``x`` is within ``tol`` (relative) of ``ref``."""
    return abs(x - ref) <= tol * abs(ref)


def _limit(grid, radius):
    """
    Return the stability limit in samples per cycle from radii over ``grid``.

    The highest rate of the grid with |z| >= 1, interpolated towards the next (stable) one;
    0.0 when the whole grid is stable, infinity when even its top is unstable.
    """
    unstable = radius >= 1.0
    if not unstable.any():
        return 0.0
    if unstable[-1]:
        return math.inf
    i = int(np.nonzero(unstable)[0].max())    # highest unstable rate; i + 1 is stable
    r0, r1 = radius[i], radius[i + 1]
    frac = (r0 - 1.0) / (r0 - r1) if r0 != r1 else 0.0
    return float(grid[i] * (grid[i + 1] / grid[i]) ** frac)


def _ats_advance(advance):
    """Return the advance a report carries: ATS taps as their lead a1 / (a0 T) in periods."""
    if not isinstance(advance, tuple):
        return advance
    c0, c1, c2 = advance
    return -(c1 + 2.0 * c2) / (c0 + c1 + c2)
