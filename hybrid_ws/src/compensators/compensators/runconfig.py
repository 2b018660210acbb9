"""
A run: the loop, the clock, how long, the guard's policy, the hosts and the link's faults.

One :class:`RunConfig` describes a run; the command line builds it, the nodes rebuild it from
their parameters, the recording stores it and the analysis reads it back (``to_dict``).
"""

from dataclasses import dataclass
import hashlib
import json
import math

from .adapt import ADAPT_WINDOW, Adaptation
from .compensator import AUTO_FALLBACKS, Compensator, parse_compensator, SWITCHABLE_KINDS
from .link import LinkFaults
from .loopconfig import LoopConfig
from .params import CLOCKS, GUARD_POLICIES, MAX_STATES, MAX_WALL_SECONDS, STATE_MESSAGE_BYTES
from .validate import checked, ConfigError

__all__ = ['config_digest', 'GuardPolicy', 'RunConfig']


@dataclass(frozen=True)
class GuardPolicy:
    """
    What the stability guard does on ALARM, as parsed from the ``guard`` run parameter.

    Attributes
    ----------
    action : {'warn', 'stop', 'fallback'}
    target : Compensator or None
        The compensator of ``fallback:COMPENSATOR``; None for ``fallback:auto`` (and for
        ``warn``/``stop``).

    """

    action: str
    target: Compensator = None

    @property
    def auto(self):
        """Tell whether the fallback is chosen by the model (``fallback:auto``)."""
        return self.action == 'fallback' and self.target is None

    @property
    def text(self):
        """Canonical text form."""
        if self.action != 'fallback':
            return self.action
        return 'fallback:' + ('auto' if self.target is None else self.target.spec)

    @classmethod
    def parse(cls, text):
        """Read the text form; None for '' (no guard); :class:`ConfigError` if it is bad."""
        allowed = ', '.join(p for p in GUARD_POLICIES if p)
        if not isinstance(text, str):
            raise ConfigError(f'guard policy must be text ({allowed}), got {text!r}')
        t = text.strip()
        if not t:
            return None
        if t in ('warn', 'stop'):
            return cls(action=t)
        head, sep, body = t.partition(':')
        if head.strip() != 'fallback' or not sep:
            raise ConfigError(f'guard policy must be one of {allowed} (or empty for no guard), '
                              f'got {text!r}')
        if not body.strip():
            raise ConfigError('guard policy fallback needs a compensator or auto, e.g. '
                              'fallback:linear')
        if body.strip() == 'auto':
            return cls(action='fallback')
        try:
            comp = parse_compensator(body)
        except ConfigError as e:
            raise ConfigError(f'guard fallback: {e}') from None
        return cls(action='fallback', target=comp)


def config_digest(text):
    """Return the digest of a run configuration's JSON text (16 hex digits of its SHA-256)."""
    return hashlib.sha256(text.encode('utf-8')).hexdigest()[:16]


@dataclass(frozen=True)
class RunConfig:
    """
    One distributed run: the loop plus how it is run and for how long.

    Parameters
    ----------
    loop : LoopConfig
    clock : {'lockstep', 'wall'}
        ``lockstep``: simulated time, the plant advances only when every output due has
        arrived (deterministic); ``wall``: real timers, time-scaled.
    time_scale : float
        Problem seconds per wall second (wall clock only), > 0.
    cycles : float
        Run length in cycles of the continuous natural frequency, > 0.
    fine_steps : int
        Plant state publications per sample period (the plant's problem-time step is T/fine_steps).
    overload : float
        Overload limit on |Q| and |alpha|; the plant stops when it is exceeded.
    guard : str
        The stability guard's policy on ALARM (:class:`GuardPolicy`; canonical text kept);
        '' runs no guard.  A fallback needs the run's compensator and the fallback to act in
        the digital computer alone (:data:`SWITCHABLE_KINDS`).
    hosts : {'local', 'netns'}
        Every node on this host, or each in a network namespace of its own.
    link : str
        Faults of the computer-plant link (:class:`~compensators.link.LinkFaults`; canonical
        text kept); needs ``hosts='netns'``.
    loop_reader : {'reliable', 'reliable_newest', 'best_effort'}
        How the plant reads the outputs and the computer the states in a wall run (lockstep
        needs ``reliable``: it waits for every message).
    adapt : {'none', 'match', 'model'}
        How the computer's design follows the realised delay (:mod:`compensators.adapt`);
        needs a law with a design advance unless ``none``.
    adapt_window : int
        Samples per estimation window and between re-designs.
    release : {'computer', 'latched'}
        Wall runs: the computer sends each output tau after its sample, or at once with its
        due instant, which the plant latches.
    late_output : {'apply', 'newest'}
        Wall runs: an output that arrives after its due instant is applied late, or skipped
        once its successor is due.
    guard_every : int
        Wall runs: the guard judges every k-th sample (the others feed its windows only).

    """

    loop: LoopConfig
    clock: str = 'lockstep'
    time_scale: float = 1.0
    cycles: float = 12.0
    fine_steps: int = 50
    overload: float = 1.0e4
    guard: str = ''
    hosts: str = 'local'
    link: str = ''
    loop_reader: str = 'reliable'
    adapt: str = 'none'
    adapt_window: int = ADAPT_WINDOW
    release: str = 'computer'
    late_output: str = 'apply'
    guard_every: int = 1

    def __post_init__(self):
        if not isinstance(self.loop, LoopConfig):
            raise ConfigError('run configuration needs a loop configuration')
        ad = Adaptation(mode=self.adapt, window=self.adapt_window)
        ad.check(self.loop.compensator)
        object.__setattr__(self, 'adapt_window', ad.window)
        checked('release', self.release, 'release')
        checked('late_output', self.late_output, 'late output')
        if self.clock == 'lockstep' and (self.release, self.late_output) != ('computer', 'apply'):
            raise ConfigError('release and late output are wall-clock settings: a lockstep run '
                              'applies every output at its instant exactly')
        every = checked('guard_every', self.guard_every, 'guard every')
        object.__setattr__(self, 'guard_every', every)
        if every != 1 and (self.clock == 'lockstep' or not self.guard):
            raise ConfigError('guard every k samples is for a guarded wall run (a lockstep '
                              'guard judges every sample: it is part of the barrier)')
        policy = GuardPolicy.parse(self.guard)
        object.__setattr__(self, 'guard', '' if policy is None else policy.text)
        checked('hosts', self.hosts, 'hosts')
        faults = LinkFaults.parse(self.link, error=ConfigError)
        if faults is not None and self.hosts != 'netns':
            raise ConfigError('link faults need the nodes on separate hosts (hosts netns)')
        object.__setattr__(self, 'link', '' if faults is None else faults.text())
        checked('loop_reader', self.loop_reader, 'loop reader')
        if self.loop_reader != 'reliable' and self.clock == 'lockstep':
            raise ConfigError('a lockstep run waits for every message: its loop readers must be '
                              'reliable (best_effort is for wall runs)')
        if policy is not None and policy.action == 'fallback':
            _check_fallback(self.loop, policy)
        if self.clock not in CLOCKS:
            raise ConfigError(f'clock must be one of {", ".join(CLOCKS)}, got {self.clock!r}')
        ts = checked('time_scale', self.time_scale, 'time scale')
        cy = checked('cycles', self.cycles)
        if isinstance(self.fine_steps, float) and not self.fine_steps.is_integer():
            raise ConfigError(f'fine steps must be an integer 1..1000, got {self.fine_steps!r}')
        fs = checked('fine_steps', self.fine_steps, 'fine steps')
        ov = checked('overload', self.overload, 'overload limit')
        object.__setattr__(self, 'time_scale', float(ts))
        object.__setattr__(self, 'cycles', float(cy))
        object.__setattr__(self, 'fine_steps', fs)
        object.__setattr__(self, 'overload', float(ov))
        states = self.n_states
        if states > MAX_STATES:
            raise ConfigError(
                f'run too large: {states:.3g} plant states (about '
                f'{states * STATE_MESSAGE_BYTES / 1e9:.3g} GB of recording) is beyond the '
                f'limit of {MAX_STATES:.0e}; use fewer cycles or fine steps')
        if self.clock == 'wall' and self.wall_seconds > MAX_WALL_SECONDS:
            raise ConfigError(f'run too long: {self.wall_seconds:.3g} wall seconds is beyond '
                              f'the limit of {MAX_WALL_SECONDS:.0f}; use fewer cycles or a '
                              'larger time scale')

    @property
    def link_faults(self):
        """Return the :class:`~compensators.link.LinkFaults` (None: a clean link)."""
        return LinkFaults.parse(self.link, error=ConfigError)

    @property
    def adaptation(self):
        """Return the :class:`~compensators.adapt.Adaptation` of the computer."""
        return Adaptation(mode=self.adapt, window=self.adapt_window)

    @property
    def guard_policy(self):
        """Return the :class:`GuardPolicy` (None: no guard)."""
        return GuardPolicy.parse(self.guard)

    @property
    def compensators(self):
        """
        Compensators the run may use, the configured one first (index 0).

        A fallback switches the computer to another entry; the computer's outputs carry the
        index in effect, so a recording says which law produced every sample.
        """
        own = self.loop.compensator
        policy = self.guard_policy
        if policy is None or policy.action != 'fallback':
            return (own,)
        if policy.target is not None:
            return (own, policy.target)
        out = [own]
        for spec in AUTO_FALLBACKS:
            comp = parse_compensator(spec)
            if comp.spec != own.spec and _usable(self.loop, comp):
                out.append(comp)
        return tuple(out)

    @property
    def n_states(self):
        """Plant state messages the run publishes (about; lockstep exactly)."""
        return (self.n_samples - 1) * self.fine_steps + 1

    @property
    def wall_seconds(self):
        """Wall duration of a wall-clock run (problem time / time scale)."""
        return self.t_end / self.time_scale

    @property
    def t_end(self):
        """Problem time at which the run ends."""
        return self.cycles * 2.0 * math.pi / self.loop.wn

    def fine_time(self, i):
        """Problem time of the plant's i-th fine step; i = j * fine_steps is exactly j T."""
        return (i / self.fine_steps) * self.loop.period

    @property
    def n_samples(self):
        """Return the number of samples taken in [0, t_end]."""
        return int(math.floor(self.t_end / self.loop.period + 1e-9)) + 1

    def to_dict(self):
        d = dict(self.loop.to_dict())
        d.update(clock=self.clock, time_scale=self.time_scale, cycles=self.cycles,
                 fine_steps=self.fine_steps, overload=self.overload, guard=self.guard,
                 hosts=self.hosts, link=self.link, loop_reader=self.loop_reader)
        if self.adapt != 'none' or self.adapt_window != ADAPT_WINDOW:
            # only then: a run of the defaults keeps the text (and digest) it had before
            d.update(adapt=self.adapt, adapt_window=self.adapt_window)
        if (self.release, self.late_output) != ('computer', 'apply'):
            d.update(release=self.release, late_output=self.late_output)
        if self.guard_every != 1:
            d.update(guard_every=self.guard_every)
        return d

    def to_json(self):
        """Return the run as the JSON text a recording's metadata holds (sorted keys)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    def digest(self):
        """
        Return a short digest of :meth:`to_json`: what a node says it ran.

        A recording's metadata holds the configuration text and the plant's start report this
        digest, so metadata edited after the run no longer matches (:func:`config_digest`).
        """
        return config_digest(self.to_json())

    @classmethod
    def from_dict(cls, d):
        loop = LoopConfig.from_dict(d)
        try:
            return cls(loop=loop, clock=d['clock'], time_scale=d['time_scale'], cycles=d['cycles'],
                       fine_steps=d['fine_steps'], overload=d['overload'],
                       guard=d.get('guard', ''), hosts=d.get('hosts', 'local'),
                       link=d.get('link', ''), loop_reader=d.get('loop_reader', 'reliable'),
                       adapt=d.get('adapt', 'none'),
                       adapt_window=d.get('adapt_window', ADAPT_WINDOW),
                       release=d.get('release', 'computer'),
                       late_output=d.get('late_output', 'apply'),
                       guard_every=d.get('guard_every', 1))
        except KeyError as e:
            raise ConfigError(f'run configuration lacks field {e.args[0]!r}') from None


def _usable(loop, comp):
    try:
        loop.with_compensator(comp)
    except ConfigError:
        return False
    return True


def _check_fallback(loop, policy):
    own = loop.compensator
    if own.kind not in SWITCHABLE_KINDS:
        raise ConfigError(f'guard fallback needs a compensator that acts in the digital computer '
                          f'alone ({_switchable_text()}); {own.spec} acts in the analog plant')
    target = policy.target
    if target is None:
        return
    if target.kind not in SWITCHABLE_KINDS:
        raise ConfigError(f'guard fallback {target.spec} acts in the analog plant; a fallback '
                          f'must act in the digital computer alone ({_switchable_text()})')
    if target.spec == own.spec:
        raise ConfigError(f'guard fallback {target.spec} is the compensator the run already uses')
    try:
        loop.with_compensator(target)
    except ConfigError as e:
        raise ConfigError(f'guard fallback {target.spec}: {e}') from None


def _switchable_text():
    return 'filters such as delay, linear, quadratic, munroe, coeffs; or input'
