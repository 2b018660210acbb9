"""
Validated description of one hybrid loop: plant, sample period, delay, compensator.

The same object is used by the analysis, the reference simulation and (serialised with
:meth:`LoopConfig.to_dict`) the ROS nodes and the MCAP recordings, so that what is simulated
is exactly what is analysed.
"""

from dataclasses import dataclass, field
import json
import math

import numpy as np

from .compensator import Compensator, parse_compensator
from .excite import Excitation, ExcitationError, parse_excitation
from .params import param
from .plant import PITCH, plant_spec, PlantError
from .rig import parse_rig, RigError
from .schedule import Schedule
from .validate import checked, ConfigError, finite

__all__ = ['default_tau_over_t', 'LoopConfig']


def _gain(name, value, where=''):
    """Check a gain (``mq`` <= 0, ``ma`` < 0, both within the table's range)."""
    v = finite(name + where, value)
    if name == 'ma' and v >= 0:
        raise ConfigError(f'ma (M_alpha){where} must be < 0 for an oscillatory plant, got {v!r}')
    if name == 'mq' and v > 0:
        raise ConfigError(f'mq (M_Q){where} must be <= 0 (a stable or undamped plant), '
                          f'got {v!r}')
    label = {'mq': 'mq (M_Q)', 'ma': 'ma (M_alpha)'}[name]
    return checked(name, v, label + where)


@dataclass(frozen=True)
class LoopConfig:
    """
    One hybrid loop.

    Parameters
    ----------
    mq : float
        Damping derivative M_Q (1/s), ``<= 0`` (the pitch plant's; None for another plant).
    ma : float
        Stiffness derivative M_alpha (1/s^2), ``< 0`` (the pitch plant's; default -1).
    period : float
        Sample period T (problem seconds), ``> 0``.
    tau_over_t : float
        Computation delay as a multiple of T, ``>= 0`` (fractional and several samples allowed);
        default :func:`default_tau_over_t` (one sample, none for ``ideal``).
    compensator : Compensator or str
    q0, alpha0 : float
        Initial state of the pitch plant (defaults Q = 0, alpha = 1, as in the paper-style
        runs); another plant starts from its document's ``initial``.
    schedule : Schedule or str, optional
        Gains and delay that change with problem time (:mod:`compensators.schedule`);
        ``mq``/``ma``/``tau_over_t`` must then equal the schedule's values at t = 0 (an
        omitted ``tau_over_t`` is taken from it).  Every breakpoint is checked like
        ``mq``/``ma``/``tau_over_t``.  With a schedule, ``corrected`` without an explicit
        analog model follows the scheduled gains.  Gains: pitch plant only; the delay: any
        plant.  Output j takes effect at (j + tau/T at jT) T; a delay that falls by a period
        or more per period would let an output overtake the one before and is refused.  The
        compensator is designed once, for tau/T at t = 0 (:meth:`at`).
    plant : PlantSpec or str, optional
        The plant (:mod:`compensators.plant`): None or ``pitch`` for the paper's loop, whose
        parameters are ``mq`` and ``ma``; a preset name, a document or its canonical text
        otherwise.
    plant_params : mapping or tuple of (name, value), optional
        Values of the plant document's parameters (another plant than pitch).
    excitation : Excitation or str, optional
        A known signal that drives the loop (:mod:`compensators.excite`), where the plant
        document's ``excitation`` says; refused for a plant that declares none, and for a
        signal at or above the Nyquist frequency of T.
    rig : Rig or str, optional
        The test rig's parts between computer and plant (:mod:`compensators.rig`: sensor
        noise, converters, saturation, a force limit); None: an ideal interface.

    """

    mq: float = None
    ma: float = None
    period: float = None
    tau_over_t: float = None
    compensator: Compensator = field(default_factory=lambda: parse_compensator('delay'))
    q0: float = None
    alpha0: float = None
    schedule: Schedule = None
    plant: object = None
    plant_params: tuple = ()
    excitation: Excitation = None
    rig: object = None

    def __post_init__(self):
        comp = parse_compensator(self.compensator)
        object.__setattr__(self, 'excitation', parse_excitation(self.excitation))
        self._post_init(comp)
        if self.rig is not None and self.rig != '':
            try:
                rig = parse_rig(self.rig, self.plant.name, self.model.outputs)
            except RigError as e:
                raise ConfigError(str(e)) from None
            object.__setattr__(self, 'rig', rig)
        else:
            object.__setattr__(self, 'rig', None)
        ex = self.excitation
        if ex is not None:
            if not self.model.excitable:
                raise ExcitationError(f'plant {self.plant.name} declares no excitation input '
                                      '(excitation: in its document says where one enters)')
            ex.check_period(self.period)
            if self.compensator.kind == 'miura-iwata' and np.any(self.model.exc_e):
                raise ExcitationError('miura-iwata modifies the analog integrator; an '
                                      'excitation of the analog side is not defined with it')

    def _post_init(self, comp):
        """Validate the plant, the gains, the schedule and the timing."""
        object.__setattr__(self, 'compensator', comp)
        try:
            spec = plant_spec(self.plant)
        except PlantError as e:
            raise ConfigError(str(e)) from None
        object.__setattr__(self, 'plant', spec)
        if not spec.is_pitch:
            self._init_general(spec, comp)
            return
        if self.plant_params:
            raise ConfigError("the pitch plant's parameters are mq (M_Q) and ma (M_alpha)")
        if self.mq is None:
            raise ConfigError('mq (M_Q) must be given')
        object.__setattr__(self, 'ma', -1.0 if self.ma is None else self.ma)
        object.__setattr__(self, 'q0', 0.0 if self.q0 is None else self.q0)
        object.__setattr__(self, 'alpha0', 1.0 if self.alpha0 is None else self.alpha0)
        ma, mq = _gain('ma', self.ma), _gain('mq', self.mq)
        sched = _parse_schedule(self.schedule)
        if sched is not None:
            for name, pts in sched.gains:
                if name == 'tau':
                    continue
                for t, v in pts:
                    _gain(name, v, f' (schedule, t = {t:g})')
                at0, own = sched.value(name, 0.0), {'mq': mq, 'ma': ma}[name]
                if at0 != own:
                    raise ConfigError(f'{name} = {own!r} disagrees with the schedule, which '
                                      f'gives {at0!r} at t = 0')
        object.__setattr__(self, 'schedule', sched)
        t, r = self._timing(comp)
        object.__setattr__(self, 'mq', mq)
        object.__setattr__(self, 'ma', ma)
        object.__setattr__(self, 'period', t)
        object.__setattr__(self, 'tau_over_t', r)
        object.__setattr__(self, 'q0', float(checked('q0', self.q0)))
        object.__setattr__(self, 'alpha0', float(checked('alpha0', self.alpha0)))
        if comp.kind == 'corrected':
            # an omitted analog-model gain is the plant's own; a scheduled one follows the
            # schedule (left None, resolved at each sample by model_at)
            follow = sched.names if sched is not None else ()
            mqh = comp.mq_hat if comp.mq_hat is not None or 'mq' in follow else mq
            mah = comp.ma_hat if comp.ma_hat is not None or 'ma' in follow else ma
            kv = ','.join(f'{k}={v!r}' for k, v in (('mq', mqh), ('ma', mah)) if v is not None)
            object.__setattr__(self, 'compensator', Compensator(
                spec='corrected' + (':' + kv if kv else ''), kind='corrected', mq_hat=mqh,
                ma_hat=mah))

    def _init_general(self, spec, comp):
        """Validate a loop of a plant other than pitch (its parameters, no pitch fields)."""
        name = spec.name
        for field_name in ('mq', 'ma', 'q0', 'alpha0'):
            if getattr(self, field_name) is not None:
                raise ConfigError(f'{field_name} belongs to the pitch plant; plant {name} takes '
                                  f'its own parameters ({", ".join(spec.parameter_names)})')
        sched = _parse_schedule(self.schedule)
        if sched is not None and sched.gain_names:
            raise ConfigError(f'gain schedules are for the pitch plant; plant {name} has none '
                              '(its delay may follow one: tau=T:V,...)')
        object.__setattr__(self, 'schedule', sched)
        raw = self.plant_params
        pairs = raw.items() if isinstance(raw, dict) else raw
        try:
            params = spec.params(dict(pairs))
            model = spec.resolve(params)
        except (PlantError, TypeError, ValueError) as e:
            raise ConfigError(str(e)) from None
        object.__setattr__(self, 'plant_params', tuple(
            (k, v) for k, v in params.items() if v != dict(spec.defaults)[k]))
        object.__setattr__(self, '_model', model)
        if comp.kind == 'corrected' and (comp.mq_hat is not None or comp.ma_hat is not None):
            raise ConfigError(f"corrected:mq=,ma= name the pitch plant's gains; plant {name} "
                              'takes plain corrected (its analog model is its own law)')
        if comp.kind == 'corrected' and model.dynamic_law:
            raise ConfigError(f'corrected needs a static law m = K y; plant {name} has a '
                              'discrete law with states of its own')
        t, r = self._timing(comp)
        object.__setattr__(self, 'period', t)
        object.__setattr__(self, 'tau_over_t', r)
        if model.law_continuous is not None:           # its discrete law at this period
            try:
                object.__setattr__(self, '_model', model.at_period(t))
            except PlantError as e:
                raise ConfigError(str(e)) from None

    def _timing(self, comp):
        """Return the checked (period, tau/T) for compensator ``comp``."""
        if self.period is None:
            raise ConfigError('period T (or samples per cycle) must be given')
        t = finite('period', self.period)
        if t <= 0:
            raise ConfigError(f'period T must be > 0, got {t!r}')
        t = checked('period', t, 'period T')
        sched = self.schedule
        pts = sched.points('tau') if sched is not None else ()
        given = self.tau_over_t
        if given is None:
            given = pts[0][1] if pts else default_tau_over_t(comp)
        r = _tau(given)
        if pts:
            if comp.preset == 'ideal':
                raise ConfigError('compensator ideal means no computation delay; it takes no '
                                  'tau schedule')
            for tb, v in pts:
                _tau(v, f' (schedule, t = {tb:g})')
            at0 = sched.value('tau', 0.0)
            if at0 != r:
                raise ConfigError(f'tau/T = {r!r} disagrees with the schedule, which gives '
                                  f'{at0!r} at t = 0')
            for (t0, v0), (t1, v1) in zip(pts, pts[1:]):
                if (v1 - v0) / (t1 - t0) * t <= -1.0:
                    raise ConfigError(
                        f'tau schedule falls from {v0:g} T to {v1:g} T between t = {t0:g} and '
                        f'{t1:g}: a period or more per period, so an output would overtake the '
                        'one before; let it fall more slowly')
        if comp.preset == 'ideal' and r != 0:
            raise ConfigError('compensator ideal means no computation delay; tau/T must be 0, '
                              f'got {r!r}')
        return t, r

    @property
    def model(self):
        """Return the plant at this loop's parameters (:class:`~compensators.plant.Plant`)."""
        m = getattr(self, '_model', None)
        if m is None:
            m = PITCH.resolve({'mq': self.mq, 'ma': self.ma})
            object.__setattr__(self, '_model', m)
        return m

    @property
    def is_pitch(self):
        """Tell whether the plant is the paper's pitch loop."""
        return self.plant.is_pitch

    @property
    def plant_text(self):
        """Short label of the plant and its parameters (pitch: 'M_Q=-1 M_alpha=-1')."""
        if self.is_pitch:
            return f'M_Q={self.mq:g} M_alpha={self.ma:g}'
        changed = ', '.join(f'{k}={v:g}' for k, v in self.plant_params)
        return f'plant {self.plant.name}' + (f' ({changed})' if changed else '')

    @property
    def short_label(self):
        """Return the plant in a few characters (pitch: 'M_Q=-1'; else :attr:`plant_text`)."""
        return f'M_Q={self.mq:g}' if self.is_pitch else self.plant_text

    @property
    def x0(self):
        """Return the initial plant state (pitch: (q0, alpha0))."""
        if self.is_pitch:
            return np.array([self.q0, self.alpha0], dtype=float)
        return self.model.x0.copy()

    def replace(self, **changes):
        """Return the same loop with some constructor fields changed."""
        kw = {'mq': self.mq, 'ma': self.ma, 'period': self.period,
              'tau_over_t': self.tau_over_t, 'compensator': self.compensator, 'q0': self.q0,
              'alpha0': self.alpha0, 'schedule': self.schedule, 'plant': self.plant,
              'plant_params': self.plant_params, 'excitation': self.excitation,
              'rig': self.rig}
        kw.update(changes)
        new = LoopConfig(**kw)
        m = getattr(self, '_model', None)
        if m is not None and getattr(new, '_model', None) is None and all(
                kw[k] == getattr(self, k) for k in ('mq', 'ma', 'plant', 'plant_params')):
            object.__setattr__(new, '_model', m)      # the same plant: resolved once
        return new

    # ---- the schedule ---------------------------------------------------------------------
    def gains_at(self, t):
        """(M_Q, M_alpha) at problem time ``t`` (constant without a schedule)."""
        if self.schedule is None:
            return self.mq, self.ma
        return (self.schedule.value('mq', t, self.mq), self.schedule.value('ma', t, self.ma))

    def model_at(self, t):
        """Analog model (M_Q_hat, M_alpha_hat) of ``corrected`` at ``t``; None otherwise."""
        comp = self.compensator
        if comp.kind != 'corrected':
            return None
        mq, ma = self.gains_at(t)
        return (mq if comp.mq_hat is None else comp.mq_hat,
                ma if comp.ma_hat is None else comp.ma_hat)

    def tau_over_t_at(self, t):
        """Return the delay tau/T at problem time ``t`` (constant without a tau schedule)."""
        if self.schedule is None:
            return self.tau_over_t
        return self.schedule.value('tau', t, self.tau_over_t)

    @property
    def tau_scheduled(self):
        """Tell whether the delay follows a schedule."""
        return self.schedule is not None and 'tau' in self.schedule.names

    def held_gains(self, t):
        """Return the loop at the gains of time ``t`` (no schedule), its nominal delay."""
        if self.schedule is None:
            return self
        if not self.is_pitch:
            return self.replace(schedule=None)
        mq, ma = self.gains_at(t)
        return self.replace(mq=mq, ma=ma, schedule=None)

    def at(self, t):
        """
        Return the loop with the gains and delay of time ``t`` held (no schedule).

        The model there: with a tau schedule the compensator keeps the design made for tau/T
        at t = 0 (:meth:`with_design_pinned`), as the computer does.
        """
        if self.schedule is None:
            return self
        r = self.tau_over_t_at(t)
        if not self.is_pitch:
            held = self.replace(schedule=None)
        else:
            mq, ma = self.gains_at(t)
            comp = self.compensator
            if comp.kind == 'corrected':
                mqh, mah = self.model_at(t)
                comp = f'corrected:mq={mqh!r},ma={mah!r}'
            held = LoopConfig(mq=mq, ma=ma, period=self.period, tau_over_t=self.tau_over_t,
                              compensator=comp, q0=self.q0, alpha0=self.alpha0)
        return held.with_design_pinned(r) if self.tau_scheduled else held

    def for_compensator(self, compensator, tau_over_t=None):
        """
        Return the loop under another compensator for a comparison of compensators.

        The delay is ``tau_over_t`` (default this loop's; 0 for ``ideal``, the no-delay
        reference) and the gain schedule is left out (the gains of t = 0).
        """
        comp = parse_compensator(compensator)
        tau = self.tau_over_t if tau_over_t is None else tau_over_t
        return self.replace(compensator=comp, schedule=None,
                            tau_over_t=0.0 if comp.preset == 'ideal' else tau)

    def with_compensator(self, compensator):
        """Return the same loop (gains, schedule, timing, initial state), another compensator."""
        return self.replace(compensator=compensator)

    # ---- derived quantities -------------------------------------------------------------
    @property
    def wn(self):
        """
        Natural frequency samples per cycle count (rad/s): the plant document's.

        The pitch document gives ``sqrt(-ma)``, the same number the loop computed itself.
        """
        return self.model.wn

    @property
    def zeta(self):
        """Continuous damping ratio -M_Q / (2 wn) (pitch plant)."""
        return -self.mq / (2.0 * self.wn)

    @property
    def samples_per_cycle(self):
        """N = 2 pi / (wn T)."""
        return 2.0 * math.pi / (self.wn * self.period)

    @property
    def tau(self):
        """Return the computation delay tau in problem seconds."""
        return self.tau_over_t * self.period

    @property
    def lead(self):
        """Lead k / T of Miura-Iwata and input compensation: as given, or tau/T + 1/2."""
        lead = self.compensator.lead
        return self.tau_over_t + 0.5 if lead is None else lead

    @property
    def k_comp(self):
        """Compensation lead k = lead T (tau + T/2 unless the compensator pins it)."""
        return self.lead * self.period

    def with_design_pinned(self, tau_over_t, period=None):
        """
        Return the loop with another delay (and period) and the compensator as designed here.

        A filter keeps its taps (``coeffs:``), Miura-Iwata and input compensation their lead
        k in seconds; ``ideal`` (no delay) becomes the plain ``c = [1]``.  What a link's extra
        delay, or a realised timing, does to a loop designed for the nominal one.  A tau
        schedule gives way to the delay given (the gains keep theirs).
        """
        comp = self.compensator
        period = self.period if period is None else period
        sched = self.schedule.without('tau') if self.tau_scheduled else self.schedule
        if comp.kind == 'filter':
            spec = 'coeffs:' + ','.join(repr(float(v)) for v in self.coeffs)
        elif comp.kind in ('miura-iwata', 'input'):
            spec = f'{comp.kind}:lead={self.k_comp / period!r}'
        else:
            spec = comp
        return self.replace(period=period, tau_over_t=tau_over_t, compensator=spec,
                            schedule=sched)

    @property
    def excited(self):
        """Tell whether a known signal drives the loop."""
        return self.excitation is not None

    def excitation_at(self, t):
        """Return the excitation g at problem time ``t`` (0 without one)."""
        return 0.0 if self.excitation is None else self.excitation.at(t)

    def sample_time(self, j):
        """Problem time of sample j, j T."""
        return j * self.period

    def release_time(self, j):
        """
        Problem time at which output j takes effect, (j + tau/T) T (tau/T at jT).

        Computed this one way everywhere, so that a release and a sample that fall on the
        same instant (tau a multiple of T) compare equal and the tie rule applies.
        """
        return (j + self.tau_over_t_at(j * self.period)) * self.period

    def outputs_due(self, t_end, t_first=0.0):
        """
        Return how many outputs take effect by ``t_end``: what a complete run releases.

        The samples are taken at ``t_first + k T`` (k = 0, 1, ...); the one taken at s takes
        effect at s + tau/T(s) T, with the delay in force at s (the schedule's, if any).  The
        count is of the samples whose release falls within the run (by ``t_end``, to 1e-9
        T).  The releases increase with k (a schedule falls by less than a period per
        period), so the last one within is found by bisection.
        """
        t_first, t_end, period = float(t_first), float(t_end), self.period

        def release(k):
            s = t_first + k * period
            return s + self.tau_over_t_at(s) * period

        eps = 1e-9 * period
        if t_end < t_first or release(0) > t_end + eps:
            return 0
        lo = int(math.floor((t_end - t_first) / period + 1e-9))  # release >= sample: the most
        if release(lo) <= t_end + eps:
            return lo + 1
        hi, lo = lo, 0                    # release(lo) within, release(hi) beyond
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if release(mid) <= t_end + eps:
                lo = mid
            else:
                hi = mid
        return lo + 1

    @property
    def coeffs(self):
        """Output filter taps c_0..c_{n-1} of the digital side."""
        return self.compensator.filter_coeffs(self.tau_over_t, self.period)

    def continuous_roots(self):
        """
        Roots of the ideal continuous loop (complex array).

        Pitch: M_Q/2 +- sqrt(M_alpha + M_Q^2/4); another plant: the eigenvalues of A + B K C,
        and with a continuous law those of the plant closed with it (:meth:`continuous_loop`).
        A discrete law has no continuous counterpart: its plant's roots with the law's direct
        gains D alone.
        """
        if not self.is_pitch:
            if self.model.law_continuous is None:
                return self.model.continuous_roots()
            s = np.linalg.eigvals(self.continuous_loop()).astype(complex)
            return s[np.lexsort((s.imag, np.abs(s)))]
        disc = complex(self.ma + self.mq * self.mq / 4.0)
        r = np.sqrt(disc)
        return np.array([self.mq / 2.0 + r, self.mq / 2.0 - r])

    def continuous_loop(self):
        """
        Return the ideal continuous loop's matrix: no sampling, no delay (a square array).

        A static law: ``A + B K C``; a continuous law ``dw/dt = A_l w + B_l y``, ``m = C_l w
        + D y`` closes the plant on the state ``[x, w]``: ``[[A + B D C, B C_l], [B_l C,
        A_l]]``.  Pitch: the same, ``A + B K C`` of its document at ``mq``, ``ma``.
        """
        m = self.model
        closed = m.closed_loop()
        if m.law_continuous is None:
            return closed
        la, lb, _ = m.law_continuous
        return np.block([[closed, np.outer(m.b, m.law_c)], [lb @ m.c, la]])

    @property
    def continuous_stable(self):
        """
        Tell whether the ideal continuous loop has no growing root (None: a discrete law).

        A root on the imaginary axis (an undamped loop, to rounding: 1e-9 of the largest
        root) does not grow; one to the right of it does.
        """
        if self.model.dynamic_law and self.model.law_continuous is None:
            return None
        s = self.continuous_roots()
        scale = max(1.0, float(np.max(np.abs(s)))) if s.size else 1.0
        return bool(not s.size or float(np.max(s.real)) <= 1e-9 * scale)

    def with_samples_per_cycle(self, n):
        """Copy at another sample rate (same tau/T)."""
        if not self.is_pitch:
            return self.replace(period=_period_for(self.wn, n))
        return LoopConfig.make(self.mq, self.ma, samples_per_cycle=n, tau_over_t=self.tau_over_t,
                               compensator=self.compensator, q0=self.q0, alpha0=self.alpha0,
                               schedule=self.schedule)

    def with_plant_params(self, **params):
        """Copy with plant parameters changed (pitch: mq, ma), the period kept."""
        if self.is_pitch:
            return self.replace(**params)
        return self.replace(plant_params=dict(self.plant_params, **params))

    @classmethod
    def make(cls, mq=None, ma=None, samples_per_cycle=None, period=None, tau_over_t=None,
             compensator='delay', q0=None, alpha0=None, schedule=None, plant=None,
             plant_params=None, excitation=None, rig=None):
        """
        Build from either a period or samples per cycle; tau/T defaults to 1 (0 for ideal).

        ``mq`` may be omitted when the schedule drives it (its value at t = 0 is taken);
        ``ma`` likewise, and defaults to -1 otherwise.  Another plant than pitch takes its
        parameters in ``plant_params``; without a period or samples per cycle it runs at its
        document's period, if it gives one.
        """
        comp = parse_compensator(compensator)
        try:
            spec = plant_spec(plant)
        except PlantError as e:
            raise ConfigError(str(e)) from None
        if not spec.is_pitch:
            if (samples_per_cycle is not None) and (period is not None):
                raise ConfigError('give exactly one of period T or samples per cycle')
            schedule = _parse_schedule(schedule)
            if schedule is not None and schedule.gain_names:
                raise ConfigError(f'gain schedules are for the pitch plant; plant {spec.name} '
                                  'has none (its delay may follow one: tau=T:V,...)')
            if period is None:          # a first look at the plant: at its own period, if any
                try:
                    own = spec.resolve(dict(plant_params or ())).period
                except (PlantError, TypeError, ValueError):
                    own = None                 # said below, by the constructor
                first = 1.0 if own is None else own
            else:
                first = period
            cfg_t = cls(plant=spec, plant_params=plant_params or (), mq=mq, ma=ma,
                        compensator=comp, q0=q0, alpha0=alpha0, period=first)
            if samples_per_cycle is not None:
                period = _period_for(cfg_t.wn, _samples_per_cycle(samples_per_cycle))
            elif period is None:
                period = cfg_t.model.period
                if period is None:
                    raise ConfigError('give exactly one of period T or samples per cycle')
            return cfg_t.replace(period=period, tau_over_t=tau_over_t, schedule=schedule,
                                 excitation=excitation, rig=rig)
        if plant_params:
            raise ConfigError("the pitch plant's parameters are mq (M_Q) and ma (M_alpha)")
        if excitation:
            raise ExcitationError('the pitch plant declares no excitation input (a plant '
                                  "document's excitation: says where one enters)")
        q0 = 0.0 if q0 is None else q0
        alpha0 = 1.0 if alpha0 is None else alpha0
        if not isinstance(schedule, Schedule):
            schedule = Schedule.parse(schedule or '', error=ConfigError)
        if mq is None:
            if schedule is None or 'mq' not in schedule.names:
                raise ConfigError('mq (M_Q) must be given (or scheduled)')
            mq = schedule.value('mq', 0.0)
        if ma is None:
            ma = -1.0 if schedule is None else schedule.value('ma', 0.0, -1.0)
        if (samples_per_cycle is None) == (period is None):
            raise ConfigError('give exactly one of period T or samples per cycle')
        ma_f = finite('ma', ma)
        if samples_per_cycle is not None:
            n = _samples_per_cycle(samples_per_cycle)
            if ma_f >= 0:
                raise ConfigError('ma (M_alpha) must be < 0 for an oscillatory plant, '
                                  f'got {ma_f!r}')
            period = _period_for(math.sqrt(-ma_f), n)
        return cls(mq=mq, ma=ma_f, period=period, tau_over_t=tau_over_t, compensator=comp,
                   q0=q0, alpha0=alpha0, schedule=schedule, rig=rig)

    def to_dict(self):
        """
        Plain-JSON form (what recordings and node parameters carry).

        The pitch plant is written as before (``plant`` ''); another plant carries its
        document's canonical text and its parameters, and no pitch fields.
        """
        if not self.is_pitch:
            d = {'plant': self.plant.text, 'plant_params': json.dumps(
                     dict(self.plant_params), sort_keys=True) if self.plant_params else '',
                 'period': self.period, 'tau_over_t': self.tau_over_t,
                 'compensator': self.compensator.spec,
                 'schedule': '' if self.schedule is None else self.schedule.text()}
            if self.excitation is not None:      # only then: older runs keep their digest
                d['excitation'] = self.excitation.to_text()
        else:
            d = {'mq': self.mq, 'ma': self.ma, 'period': self.period,
                 'tau_over_t': self.tau_over_t, 'compensator': self.compensator.spec,
                 'q0': self.q0, 'alpha0': self.alpha0,
                 'schedule': '' if self.schedule is None else self.schedule.text(),
                 'plant': '', 'plant_params': ''}
        if self.rig is not None:                 # likewise
            d['rig'] = self.rig.to_text()
        return d

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`; raises :class:`ConfigError` on a missing or bad field."""
        try:
            plant = d.get('plant', '')
            if plant:
                raw = d.get('plant_params', '')
                try:
                    params = json.loads(raw) if raw else {}
                except ValueError:
                    raise ConfigError(f'plant parameters are not JSON: {raw!r}') from None
                if not isinstance(params, dict):
                    raise ConfigError(f'plant parameters must be a mapping, got {raw!r}')
                return cls(plant=plant, plant_params=params, period=d['period'],
                           tau_over_t=d['tau_over_t'], compensator=d['compensator'],
                           schedule=d.get('schedule', ''),
                           excitation=d.get('excitation', '') or None,
                           rig=d.get('rig', '') or None)
            return cls(mq=d['mq'], ma=d['ma'], period=d['period'], tau_over_t=d['tau_over_t'],
                       compensator=d['compensator'], q0=d.get('q0', 0.0),
                       alpha0=d.get('alpha0', 1.0), schedule=d.get('schedule', ''),
                       excitation=d.get('excitation', '') or None,
                       rig=d.get('rig', '') or None)
        except KeyError as e:
            raise ConfigError(f'loop configuration lacks field {e.args[0]!r}') from None
        except TypeError as e:
            raise ConfigError(f'loop configuration is malformed: {e}') from None


def _parse_schedule(sched):
    if isinstance(sched, Schedule):
        return sched
    return Schedule.parse('' if sched is None else sched, error=ConfigError)


def _tau(value, where=''):
    """Check a delay tau/T (>= 0, within the table's range)."""
    r = finite('tau/T' + where, value)
    if r < 0:
        raise ConfigError(f'tau/T{where} must be >= 0, got {r!r}')
    return checked('tau_over_t', r, 'tau/T' + where)


def default_tau_over_t(comp):
    """Return the delay a loop takes when none is given: one sample, none for ``ideal``."""
    return 0.0 if comp.preset == 'ideal' else 1.0


def _samples_per_cycle(value):
    n = finite('samples per cycle', value)
    if n < 2:
        raise ConfigError(f'samples per cycle must be >= 2, got {n!r}')
    return n


def _period_for(wn, n):
    """Sample period of ``n`` samples per cycle of ``wn``, checked against the table."""
    period = 2.0 * math.pi / (wn * n)
    p = param('period')
    if not p.lo <= period <= p.hi:
        raise ConfigError(f'samples per cycle {n:g} gives T = {period:.3g} s, outside the '
                          f'allowed period {p.describe_range()} s')
    return period
