"""
The two halves of the loop as step objects, the reference simulation, the ideal solution.

:class:`AnalogPlant` and :class:`DigitalComputer` are what the ROS nodes run; the
reference simulation composes the same objects in one process, event by event, so a
lockstep distributed run must reproduce it to rounding.
"""

from dataclasses import dataclass
import math
import time

import numpy as np

from .adapt import (adaptable, Adaptation, DelayEstimator, Design, design_advance, redesign,
                    with_advance)
from .ats import AtsEstimator
from .compensator import SWITCHABLE_KINDS
from .design import munroe
from .linalg import expm, ExpmSeries
from .loop import analog_model, law_gains, loop_model, ordered_sum, plant_ab

__all__ = ['AnalogPlant', 'DigitalComputer', 'simulate', 'Trajectory', 'ideal_solution',
           'iterate_loop', 'forced_response', 'reference_response', 'BUMPLESS_SAMPLES',
           'MAX_TAPS', 'IDEAL_STEPS_PER_CYCLE', 'outputs_of']

#: an excited loop's ideal: a chirp or sine is interpolated linearly on this many steps per
#: cycle of its highest frequency (relative error about (2 pi / 1000)^2 / 8 = 5e-6, a
#: chirp's end, where it steps to zero, the most: about 1e-4)
IDEAL_STEPS_PER_CYCLE = 1000


class AnalogPlant:
    """
    The analog side: exact integration of the plant for the input it holds.

    The input law follows the compensator: a staircase (zero-order hold), the first-order
    hold ramp through the last two releases, the corrected-inputs analog model of the law in
    the plant's own feedback (A + B K_hat C), or Miura-Iwata's modified integrator (its state
    x' = x + k A x integrates with B + k A B and is reported as x' + k B u; for the pitch
    plant Q_int + k u).  A corrected-inputs model that follows a gain schedule takes the
    gains of each sample instant jT for the period [jT, (j+1)T).

    Parameters
    ----------
    cfg : LoopConfig

    """

    def __init__(self, cfg):
        comp = cfg.compensator
        self.cfg = cfg
        self.model = cfg.model
        self.period = cfg.period
        self.foh = comp.kind == 'foh'
        self.k = cfg.k_comp if comp.kind == 'miura-iwata' else 0.0
        self.mhat = cfg.model_at(0.0) if cfg.is_pitch else analog_model(cfg)
        # the model changes at sample instants only when it follows a schedule
        self.follow = self.mhat is not None and cfg.schedule is not None
        # an excitation on the analog side: the linear interpolation of g(jT), so its slope
        # changes at the sample instants too
        e = cfg.model.exc_e
        self.exc_e = e if cfg.excited and e is not None and np.any(e) else None
        self.j_exc = 0
        self._set_excitation(0)
        self.j_model = 0
        self.b = plant_ab(cfg, np.array([cfg.period]))[1][0]
        self._set_model(self.mhat)
        self.x = np.array(cfg.x0, dtype=float)   # the plant state (Miura-Iwata: x + k A x)
        self.kb = self.k * self.model.b          # what Miura-Iwata adds to the report per u
        self.t = 0.0
        self.y_cur = 0.0
        self.y_prev = 0.0
        self.t_rel = 0.0
        self.releases = 0

    def _set_model(self, mhat):
        model = self.model
        a = model.a.copy()
        if mhat is not None:
            mhat = np.asarray(mhat, dtype=float)
            a = a + np.outer(model.b, ordered_sum(mhat, model.c))
        self.mhat, self.a, self._cache, self._series = mhat, a, {}, None

    def _set_excitation(self, j):
        """Hold g's interpolation over [jT, (j+1)T): its value at jT and its slope."""
        self.j_exc = j
        if self.exc_e is None:
            return
        cfg = self.cfg
        t0, t1 = cfg.sample_time(j), cfg.sample_time(j + 1)
        g0, g1 = cfg.excitation_at(t0), cfg.excitation_at(t1)
        self.g_t0, self.g_0, self.g_slope = t0, g0, (g1 - g0) / (t1 - t0)

    def excitation_now(self, t=None):
        """Return the excitation the analog side integrates at ``t`` (0 if none enters it)."""
        if self.exc_e is None:
            return 0.0
        t = self.t if t is None else t
        return self.g_0 + (t - self.g_t0) * self.g_slope

    def _maps(self, h):
        """
        Return the exact maps of a step ``h`` (state, held input, its ramp, excitation's).

        A step length seen before is a cache hit (lockstep: the fine step and the release
        offsets); a new one (every step of a wall-clock plant) costs one series evaluation.
        """
        m = self._cache.get(h)
        if m is None:
            if self._series is None:
                n = self.a.shape[0]
                ex = self.exc_e is not None
                aug = np.zeros((n + 4, n + 4) if ex else (n + 2, n + 2))
                aug[:n, :n] = self.a
                aug[:n, n] = self.b
                aug[n, n + 1] = 1.0
                if ex:
                    aug[:n, n + 2] = self.exc_e
                    aug[n + 2, n + 3] = 1.0
                self._series = ExpmSeries(aug)
            n, ex = self.a.shape[0], self.exc_e is not None
            e = self._series(h)
            m = (e[:n, :n].copy(), e[:n, n].copy(), e[:n, n + 1].copy())
            if ex:
                m = m + (e[:n, n + 2].copy(), e[:n, n + 3].copy())
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[h] = m
        return m

    def input_at(self, t=None):
        """Held input u(t) (for corrected inputs: the held correction)."""
        t = self.t if t is None else t
        if self.foh:
            return self.y_cur + (t - self.t_rel) * (self.y_cur - self.y_prev) / self.period
        return self.y_cur

    def advance_to(self, t_new):
        """Integrate exactly from the current time to ``t_new`` (no input change inside)."""
        if t_new < self.t:
            raise ValueError(f'time must not go backwards ({self.t} -> {t_new})')
        if self.follow:
            while True:
                t_next = self.cfg.sample_time(self.j_model + 1)
                if t_next > t_new:
                    break
                self._advance_excited(t_next)
                self.j_model += 1
                self._set_model(self.cfg.model_at(t_next))
        self._advance_excited(t_new)

    def _advance_excited(self, t_new):
        """Integrate to ``t_new``, breaking at the sample instants where g's slope changes."""
        if self.exc_e is not None:
            while True:
                t_next = self.cfg.sample_time(self.j_exc + 1)
                if t_next > t_new:
                    break
                self._advance(t_next)
                self._set_excitation(self.j_exc + 1)
        self._advance(t_new)

    def _advance(self, t_new):
        h = t_new - self.t
        if h > 0:
            maps = self._maps(h)
            e, f0, f1 = maps[:3]
            if self.foh:
                u1 = (self.y_cur - self.y_prev) / self.period
                self.x = e @ self.x + f0 * self.input_at() + f1 * u1
            else:               # a held input: no ramp term (it would add 0)
                self.x = e @ self.x + f0 * self.y_cur
            if self.exc_e is not None:
                self.x = self.x + maps[3] * self.excitation_now() + maps[4] * self.g_slope
        self.t = t_new

    def release(self, y):
        """Let a new digital output take effect now."""
        self.y_prev = self.y_cur
        self.y_cur = float(y)
        self.t_rel = self.t
        self.releases += 1

    def measured(self):
        """
        Return the state as the analog side reports it, a tuple of floats (pitch: (Q, alpha)).

        Miura-Iwata reports x' + k B u (for the pitch plant Q_int + k u and alpha).
        """
        if self.k == 0.0:
            return tuple(float(v) for v in self.x)
        u = self.input_at()
        return tuple(float(v + kb * u) for v, kb in zip(self.x, self.kb))

    def applied_moment(self):
        """Input acting on the plant now (model plus correction for corrected inputs)."""
        u = self.input_at()
        if self.mhat is not None:
            return float(ordered_sum(self.mhat, outputs_of(self.model, self.x)) + u)
        return float(u)


#: a switch of compensator ramps the output's step out over this many samples (bumpless):
#: the first output after the switch equals the old law's, then the difference falls linearly
BUMPLESS_SAMPLES = 4
#: longest filter history the computer keeps (the longest filter a compensator may have)
MAX_TAPS = 12


def outputs_of(model, x):
    """C x as a tuple of floats (the state itself when C is the identity)."""
    if model.identity_c:
        return tuple(float(v) for v in x)
    return tuple(float(ordered_sum(row, x)) for row in model.c)


class DigitalComputer:
    """
    The digital side: m_j from the sampled outputs by the plant's law, then the output filter.

    The plain values m_j = K y_j (pitch: M_Q Q_j + M_alpha alpha_j) are kept whatever the
    compensator, so a switch (:meth:`switch`) to another digital-side law starts from the true
    history.  At the switch sample the output is the old law's; the new law's difference from
    it is ramped out over :data:`BUMPLESS_SAMPLES` samples.  That transient is an input to the
    loop, not part of its recursion, so the loop's roots after the switch are the new law's.
    Input compensation extrapolates the outputs, C (x + k (A x + B u)), from the reported
    state.  A discrete law (``law`` of the plant document) keeps a state of its own, advanced
    with the outputs the law in use was given.

    The computer notes its sample instants and, through :meth:`released`, the instants its
    outputs take effect, and keeps the estimate of the realised timing over the window
    (:attr:`estimate`, :mod:`compensators.adapt`).  With an adaptation, every ``window``
    samples it re-designs the configured law from that estimate, and a new
    design takes effect at the next sample, bumplessly as a switch does (:attr:`designs`).
    After a switch to another law of the table the design is left alone.

    Parameters
    ----------
    cfg : LoopConfig
    compensators : sequence of Compensator, optional
        The laws :meth:`switch` may select by index; the configured one first (the default:
        only it).
    adapt : Adaptation, optional
        How the design follows the delay (default: it does not).

    """

    def __init__(self, cfg, compensators=None, adapt=None):
        self.cfg = cfg
        self.model = cfg.model
        self.table = tuple(compensators) if compensators else (cfg.compensator,)
        if self.table[0].spec != cfg.compensator.spec:
            raise ValueError('the first compensator of the table must be the configured one')
        self.adapt = adapt if adapt is not None else Adaptation()
        self.adapt.check(cfg.compensator)
        self.estimator = DelayEstimator(self.adapt.window)
        self._estimate = None                     # see estimate; _t_est: the last sample's t
        self._t_est = None
        self.advance = design_advance(cfg) if adaptable(cfg.compensator) else 0.0
        self.designs = []                         # Design, one per change
        self.redesign_seconds = []                # the wall time of each re-design
        self.pending_design = None
        self.k = cfg.k_comp
        self.active = 0
        self.pending = None
        self.offset = 0.0
        self.since_switch = BUMPLESS_SAMPLES
        self.switches = []                        # (sample j, from index, to index)
        # ATS: its fit of the actuator's inverse, and the taps that follow it
        self.ats = (AtsEstimator(cfg.compensator.ats, cfg.period)
                    if cfg.compensator.preset == 'ats' else None)
        self._law(0)
        self.gains = self._gains(0.0)
        self.w = np.zeros(self.model.n_law)       # the discrete law's own state
        self.hist = np.zeros(MAX_TAPS)            # plain m_j, m_{j-1}, ...
        self.samples = 0
        # an excitation that enters the law: F g (a discrete law: D_e g, its state B_e g)
        model = self.model
        self.exc_law = cfg.excited and (model.exc_law_d != 0.0 or (
            model.exc_law_b is not None and bool(np.any(model.exc_law_b))))
        self.g = 0.0                              # the excitation at the newest sample
        self.rig = cfg.rig                        # the rig's sensors and converters, or None
        if self.rig is not None and any(c.kind == 'input' for c in self.table):
            raise ValueError("input compensation reads the plant's state, not the measured "
                             'outputs a rig (--rig) gives the computer')

    def _law(self, i):
        comp = self.table[i]
        if i and comp.kind not in SWITCHABLE_KINDS:
            raise ValueError(f'cannot switch to {comp.spec}: it acts in the analog plant')
        self.kind = comp.kind
        self.k = self.cfg.k_comp
        if i == 0 and self.adapt.active:           # the design in use
            if comp.kind == 'input':
                self.k = self.advance * self.cfg.period
                self.c = np.array([1.0])
            else:
                self.c = np.asarray(munroe(comp.taps, comp.degree, self.advance), dtype=float)
        else:
            self.c = np.asarray(comp.filter_coeffs(self.cfg.tau_over_t, self.cfg.period),
                                dtype=float)
            if comp.preset == 'ats' and self.ats is not None:
                self.c = np.asarray(self.ats.taps)
        if self.c.size > MAX_TAPS:
            raise ValueError(f'{comp.spec}: more than {MAX_TAPS} filter taps')

    def _gains(self, t):
        if not self.cfg.is_pitch:
            return tuple(float(v) for v in law_gains(self.cfg))
        mq, ma = self.cfg.gains_at(t)
        mhat = self.cfg.model_at(t)
        if mhat is not None:                       # corrected inputs: the correction only
            return mq - mhat[0], ma - mhat[1]
        return mq, ma

    def switch(self, i):
        """Use law ``i`` of the table from the next sample on (no effect if it is in use)."""
        i = int(i)
        if not 0 <= i < len(self.table):
            raise ValueError(f'no compensator {i} (the table has {len(self.table)})')
        self.pending = None if i == self.active else i

    def _extrapolated(self, x, u_now):
        """Input compensation's outputs C (x + k (A x + B u))."""
        a, b, k = self.model.a, self.model.b, self.k
        xe = tuple(x[i] + k * (ordered_sum(a[i], x) + b[i] * u_now) for i in range(len(x)))
        return outputs_of(self.model, xe)

    def _law_out(self, y):
        """Return m of the plant's law for outputs ``y`` at the law's present state."""
        m = ordered_sum(self.gains, y)
        if self.model.dynamic_law:
            m = float(self.model.law_c @ self.w) + m
        if self.exc_law:
            m = m + self.model.exc_law_d * self.g
        return m

    def _output(self, x, y, u_now, m_plain):
        """(m_j, y_j) of the law in use (the history already holds m_plain as its newest)."""
        if self.kind == 'input':
            m = self._law_out(self._extrapolated(x, u_now))
            return m, m
        return m_plain, float(self.c @ self.hist[:self.c.size])

    def compute(self, x, u_now=0.0, t=0.0, j=None):
        """
        Return (m_j, y_j) for a sample of the reported state ``x`` taken at problem time ``t``.

        ``u_now`` is the output held at the sample instant; ``t`` matters only when the
        gains follow a schedule.  ``j`` is the sample's number (default: how many samples
        came before), which a rig's noise is drawn for; y_j is what the rig's converter
        sends, where there is one.
        """
        if self.cfg.schedule is not None:
            self.gains = self._gains(t)
        self.estimator.sampled(t)
        if self.exc_law:
            self.g = self.cfg.excitation_at(t)
        x = tuple(float(v) for v in x)
        y = outputs_of(self.model, x)
        if self.rig is not None:
            y = self.rig.measure(self.samples if j is None else j, y)
        m_plain = self._law_out(y)
        self.hist[1:] = self.hist[:-1]            # in place: no array per sample
        self.hist[0] = m_plain
        nxt = self.pending        # read once: a node may set it from another thread
        if nxt is not None:
            _, y_old = self._output(x, y, u_now, m_plain)
            self.switches.append((self.samples, self.active, nxt))
            self.active, self.pending = nxt, None
            self._law(nxt)
            _, y_new = self._output(x, y, u_now, m_plain)
            self.offset, self.since_switch = y_old - y_new, 0
        elif self.pending_design is not None and self.active == 0:
            _, y_old = self._output(x, y, u_now, m_plain)
            new, radius, err, est = self.pending_design
            self.designs.append(Design(j=self.samples, t=float(t), old=self.advance, new=new,
                                       predicted_radius=radius, error=err,
                                       delay=math.nan if est is None else est.delay,
                                       period=math.nan if est is None else est.period))
            self.advance = new
            self._law(0)
            _, y_new = self._output(x, y, u_now, m_plain)
            self.offset, self.since_switch = y_old - y_new, 0
        self.pending_design = None
        m, out = self._output(x, y, u_now, m_plain)
        if self.model.dynamic_law:
            seen = self._extrapolated(x, u_now) if self.kind == 'input' else y
            self.w = self.model.law_a @ self.w + self.model.law_b @ np.asarray(seen)
            if self.exc_law:
                self.w = self.w + self.model.exc_law_b * self.g
        if self.since_switch < BUMPLESS_SAMPLES:
            out += self.offset * (1.0 - self.since_switch / BUMPLESS_SAMPLES)
            self.since_switch += 1
        self.samples += 1
        self._adapt(t)
        if self.ats is not None and self.active == 0:
            # the target is the law's output, the measured displacement the first output
            if self.ats.note(m_plain, y[0], out):
                self.c = np.asarray(self.ats.taps)      # from the next sample on
        if self.rig is not None:
            out = self.rig.command(out)
        return float(m), float(out)

    def use_design(self, advance):
        """Use the configured law at ``advance`` from the next sample on, bumplessly."""
        self.pending_design = (float(advance), math.nan, math.nan, None)

    def released(self, t_sample, t_release):
        """Note that the output of the sample of ``t_sample`` takes effect at ``t_release``."""
        self.estimator.released(t_sample, t_release)

    @property
    def estimate(self):
        """
        Return the estimate of the realised timing at the last sample (None before one).

        Worked out when asked (a node's diagnostics ask once a second; a re-design at the
        end of each window), not at every sample: the statistics cost more than the law.
        """
        if self._estimate is None and self._t_est is not None:
            self._estimate = self.estimator.estimate(self._t_est)
        return self._estimate

    def _adapt(self, t):
        """At the end of a window: estimate the timing, re-design from the next sample on."""
        self.estimator.advance(t)
        self._estimate, self._t_est = None, t
        if not self.adapt.active or self.samples % self.adapt.window:
            return
        est = self.estimate
        if est is None:
            return
        if self.active != 0:
            return
        if est.delays < self.adapt.window:
            return
        t0 = time.perf_counter()
        loop = with_advance(self.cfg.held_gains(t), self.advance)
        new, radius, err = redesign(self.adapt.mode, loop, est, self.adapt.margin)
        self.redesign_seconds.append(time.perf_counter() - t0)
        if new != self.advance:
            self.pending_design = (new, radius, err, est)


@dataclass
class Trajectory:
    """
    Sampled trajectory of a loop run (index j = sample number).

    ``x`` holds the sampled states as the digital side received them (one column per state of
    the plant, ``names``), ``m`` the computed values, ``y`` the released outputs (released at
    ``t + tau``); ``switches`` the compensator switches made, (sample j, from index, to
    index); ``advance`` the design advance in use at each sample and ``designs`` the changes
    of design (:class:`~compensators.adapt.Design`) of an adaptive run; ``law_states`` a
    discrete law's own state w_j at each sample (the one m_j is computed from; None for a
    static law).  ``q`` and ``alpha`` are the pitch plant's two columns.
    """

    t: np.ndarray
    x: np.ndarray
    m: np.ndarray
    y: np.ndarray
    overload_at: float = None
    switches: tuple = ()
    names: tuple = ('Q', 'alpha')
    advance: np.ndarray = None
    designs: tuple = ()
    law_states: np.ndarray = None

    @property
    def q(self):
        """Return the sampled Q (the pitch plant's first state)."""
        return self.x[:, 0]

    @property
    def alpha(self):
        """Return the pitch plant's second state, the sampled angle of attack."""
        return self.x[:, 1]

    def state(self, name):
        """Return the column of the state called ``name``."""
        return self.x[:, self.names.index(name)]


def simulate(cfg, n_samples, overload=None, switches=(), compensators=None, on_sample=None,
             adapt=None):
    """
    Simulate the sampled loop event by event (the reference the distributed runs must match).

    Samples at t_j = j T, releases at t_j + tau; where both fall on one instant the
    sample sees the value before the change.

    Parameters
    ----------
    cfg : LoopConfig
        The loop to simulate.
    n_samples : int
        Samples to take (fewer when an overload stops the run).
    overload : float, optional
        Stop when a reported state's magnitude exceeds this or the plant document's limit of
        that state (:meth:`~compensators.plant.Plant.state_limits`; ``overload_at`` gives the
        time), or is not finite; a rig's force limit stops it likewise (at the first sample
        beyond it).  None: no overload check.
    switches : sequence of (int, int)
        (sample j, compensator index): from sample j on the computer uses that law of
        ``compensators`` (:meth:`DigitalComputer.switch`), as a guard's fallback does.
    compensators : sequence of Compensator, optional
        The laws the switches name (e.g. ``RunConfig.compensators``).
    on_sample : callable, optional
        ``on_sample(j, t, x, m, law, advance)`` after each sample (``x``: the sampled state
        as a tuple; ``law``: the index in use; ``advance``: its design advance);
        a returned index is a switch from sample j + 1 on (how a guard in the loop acts,
        :func:`compensators.guard.simulate_guarded`).
    adapt : Adaptation, optional
        How the computer's design follows the delay (``RunConfig.adaptation``).

    Returns
    -------
    Trajectory

    """
    plant = AnalogPlant(cfg)
    comp = DigitalComputer(cfg, compensators, adapt)
    at = dict(switches)
    r = cfg.tau_over_t
    ts, xs, ms, ys, adv, ws = [], [], [], [], [], []
    keep_w = cfg.model.dynamic_law
    pending = []                                  # (time, y)
    over_at = None
    limits = None if overload is None else cfg.model.state_limits(overload)
    for j in range(n_samples):
        t_s = cfg.sample_time(j)
        while pending and pending[0][0] < t_s:
            tr, y = pending.pop(0)
            plant.advance_to(tr)
            plant.release(y)
        plant.advance_to(t_s)
        x = plant.measured()
        if limits is not None and cfg.model.beyond(x, limits) is not None:
            over_at = t_s
            break
        if cfg.rig is not None and cfg.rig.force_exceeded(outputs_of(cfg.model, x)) is not None:
            over_at = t_s
            break
        if j in at:
            comp.switch(at[j])
        if keep_w:
            ws.append(comp.w.copy())
        m, y = comp.compute(x, plant.input_at(), t_s)
        ts.append(t_s), xs.append(x), ms.append(m), ys.append(y), adv.append(comp.advance)
        if on_sample is not None:
            nxt = on_sample(j, t_s, x, m, comp.active, comp.advance)
            if nxt is not None:
                comp.switch(nxt)
        pending.append((cfg.release_time(j), y))
        comp.released(t_s, pending[-1][0])
        if r == 0 and not cfg.tau_scheduled:
            tr, yv = pending.pop(0)
            plant.release(yv)
    n = cfg.model.n
    return Trajectory(t=np.array(ts), x=np.array(xs, dtype=float).reshape(len(xs), n),
                      m=np.array(ms), y=np.array(ys), overload_at=over_at,
                      switches=tuple(comp.switches), names=cfg.model.states,
                      advance=np.array(adv), designs=tuple(comp.designs),
                      law_states=np.array(ws).reshape(len(ws), cfg.model.n_law)
                      if keep_w else None)


def forced_response(cfg, n_samples):
    """
    Return the sampled response to the excitation alone, from rest: (n_samples, n + 2).

    The loop model's input columns iterated from s_0 = 0 (states as reported, m, y); an
    excited run less this is its free response, whose modes are the loop's roots.
    """
    lm = loop_model(cfg)
    mat, meas = lm.matrix[0], lm.meas_rows[0]
    n = lm.n
    out = np.zeros((n_samples, n + 2))
    if not lm.excited:
        return out
    g = cfg.excitation_at(cfg.sample_time(np.arange(n_samples + 1)))
    s = np.zeros(lm.size)
    for j in range(n_samples):
        out[j, :n] = meas @ s
        out[j, n] = lm.m_row[0] @ s + lm.m_exc[0] * g[j]
        out[j, n + 1] = lm.y_row[0] @ s + lm.y_exc[0] * g[j]
        s = mat @ s + lm.exc0[0] * g[j] + lm.exc1[0] * g[j + 1]
    return out


def _ideal_excited(cfg, t):
    """
    Return the ideal continuous loop driven by its excitation at times ``t`` (any order).

    dx/dt = (A + B K C) x + (E + B F) g(t) (:func:`_driven`).
    """
    model = cfg.model
    return _driven(cfg, model.closed_loop(), model.exc_e + model.b * model.exc_law_d, cfg.x0, t)


def reference_response(cfg, t):
    """
    Return the plant document's reference system under the excitation, from rest (K, q).

    The all-numerical structure the RTHS criteria J4-J9 compare with (``reference`` of the
    document: dr/dt = A r + E g, outputs C r), at problem times ``t`` (any order).
    """
    ref = cfg.model.reference
    if ref is None or not cfg.excited:
        raise ValueError(f'plant {cfg.model.name} has no reference, or the loop no excitation')
    t = np.atleast_1d(np.asarray(t, dtype=float))
    r = _driven(cfg, ref['a'], ref['e'], np.zeros(ref['a'].shape[0]), t)
    return r @ ref['c'].T


def _driven(cfg, a, e, x0, t):
    """
    Return dx/dt = A x + E g(t) from ``x0`` at times ``t``, g the loop's excitation.

    g is interpolated linearly on steps h and that interpolant integrated exactly: h is at
    most T, and at most a cycle of a chirp's or sine's highest frequency over
    :data:`IDEAL_STEPS_PER_CYCLE`, a record's shortest step or a synthetic motion's own step
    (the interpolation error is O(h^2 g''), far below the sampling's own effect).
    """
    n = a.shape[0]
    ex = cfg.excitation
    h = cfg.period
    if ex.highest_frequency is not None:
        h = min(h, 1.0 / (IDEAL_STEPS_PER_CYCLE * ex.highest_frequency))
    elif ex.kind == 'record':
        h = min(h, float(np.min(np.diff(ex.times))))
    else:
        h = min(h, dict(ex.params)['dt'])
    t_max = float(np.max(t)) if t.size else 0.0
    k_max = int(math.ceil(t_max / h)) + 1
    grid = np.arange(k_max + 1) * h
    g = cfg.excitation_at(grid)

    def maps(hs):
        aug = np.zeros((hs.size, n + 2, n + 2))
        aug[:, :n, :n] = a
        aug[:, :n, n] = e
        aug[:, n, n + 1] = 1.0
        ex = expm(aug * hs[:, None, None])
        return ex[:, :n, :n], ex[:, :n, n], ex[:, :n, n + 1]
    phi, f0, f1 = (m[0] for m in maps(np.array([h])))
    xs = np.empty((k_max + 1, n))
    xs[0] = x0
    for k in range(k_max):
        xs[k + 1] = phi @ xs[k] + f0 * g[k] + f1 * (g[k + 1] - g[k]) / h
    k = np.minimum(np.floor(t / h).astype(int), k_max - 1)
    rest = t - grid[k]
    ph, q0, q1 = maps(rest)
    slope = (g[k + 1] - g[k]) / h
    return (np.einsum('kij,kj->ki', ph, xs[k]) + q0 * g[k][:, None] +
            q1 * slope[:, None])


def iterate_loop(cfg, n_samples):
    """
    Compute the sampled (x..., m, y) by iterating the loop matrix (pitch: Q, alpha, m, y).

    An independent path to :func:`simulate`'s samples: an array (n_samples, n + 2); an
    excitation enters through the model's input columns.
    """
    lm = loop_model(cfg)
    mat, meas = lm.matrix[0], lm.meas_rows[0]
    s = lm.initial_state(cfg)
    n = lm.n
    out = np.empty((n_samples, n + 2))
    g = (cfg.excitation_at(cfg.sample_time(np.arange(n_samples + 1))) if lm.excited
         else np.zeros(n_samples + 1))
    for j in range(n_samples):
        out[j, :n] = meas @ s
        out[j, n] = lm.m_row[0] @ s
        out[j, n + 1] = lm.y_row[0] @ s
        if lm.excited:
            out[j, n] += lm.m_exc[0] * g[j]
            out[j, n + 1] += lm.y_exc[0] * g[j]
            s = mat @ s + lm.exc0[0] * g[j] + lm.exc1[0] * g[j + 1]
        else:
            s = mat @ s
    return out


def ideal_solution(cfg, t, q0=None, alpha0=None):
    """
    Continuous solution of the ideal loop (no sampling, no delay): dx/dt = (A + B K C) x.

    An excited loop (another plant than pitch, a static law) is driven by its excitation,
    dx/dt = (A + B K C) x + (E + B F) g(t) (:func:`_ideal_excited`).
    For the pitch plant dQ/dt = M_Q Q + M_alpha alpha, dalpha/dt = Q; ``q0``/``alpha0``
    override its initial state.  With constant gains x(t) = exp(A t) x0.  With a gain
    schedule (pitch only) the gains change with t; the solution is then integrated with the
    fourth-order Magnus method (two Gauss points) on steps of at most 1/200 of the fastest
    natural period that never straddle a breakpoint, so its error is far below any sampling
    effect.  ``t`` must not decrease.

    Returns an array (len(t), n) (pitch: (Q, alpha)).
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if not cfg.is_pitch:
        if cfg.model.dynamic_law:
            raise ValueError(f'plant {cfg.model.name} has a discrete law: its loop has no '
                             'continuous ideal')
        if cfg.excited:
            return _ideal_excited(cfg, t)
        e = expm(cfg.model.closed_loop()[None, :, :] * t[:, None, None])
        return e @ cfg.x0
    x0 = np.array([cfg.q0 if q0 is None else q0, cfg.alpha0 if alpha0 is None else alpha0])
    if cfg.schedule is None or not cfg.schedule.gain_names:     # the delay plays no part
        a = np.array([[cfg.mq, cfg.ma], [1.0, 0.0]])
        e = expm(a[None, :, :] * t[:, None, None])
        return e @ x0
    if t.size and (np.any(np.diff(t) < 0) or t[0] < 0):
        raise ValueError('times must be >= 0 and must not decrease')
    if not t.size:
        return np.zeros((0, 2))
    sched = cfg.schedule
    ma_min = min([cfg.ma] + [v for _, v in sched.points('ma')])
    h_max = 2.0 * math.pi / math.sqrt(-ma_min) / 200.0
    breaks = sorted({tb for name in sched.gain_names for tb, _ in sched.points(name)})
    knots = np.unique(np.concatenate([[0.0], t, [b for b in breaks if 0.0 < b < t[-1]]]))
    grid = [knots[0]]
    for lo, hi in zip(knots[:-1], knots[1:]):
        k = max(1, int(math.ceil((hi - lo) / h_max)))
        grid.extend(lo + (hi - lo) * np.arange(1, k + 1) / k)
        grid[-1] = hi
    grid = np.asarray(grid)
    lo, h = grid[:-1], np.diff(grid)
    c = math.sqrt(3.0) / 6.0

    def a_at(tt):
        mq = np.array([cfg.gains_at(v)[0] for v in tt])
        ma = np.array([cfg.gains_at(v)[1] for v in tt])
        a = np.zeros((tt.size, 2, 2))
        a[:, 0, 0], a[:, 0, 1], a[:, 1, 0] = mq, ma, 1.0
        return a
    a1 = a_at(lo + (0.5 - c) * h)
    a2 = a_at(lo + (0.5 + c) * h)
    comm = a2 @ a1 - a1 @ a2
    omega = 0.5 * h[:, None, None] * (a1 + a2) + (math.sqrt(3.0) / 12.0) * (
        h * h)[:, None, None] * comm
    steps = expm(omega)
    xs = np.empty((grid.size, 2))
    xs[0] = x0
    for i in range(steps.shape[0]):
        xs[i + 1] = steps[i] @ xs[i]
    return xs[np.searchsorted(grid, t)]
