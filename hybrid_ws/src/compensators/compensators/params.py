"""
The one table of run parameters: name, type, default, allowed range, description.

The configuration objects (:class:`~compensators.loopconfig.LoopConfig`,
:class:`~compensators.runconfig.RunConfig`) validate against it, the ROS nodes build their
parameter descriptors from it, and the command line goes through the configuration objects,
so a value is allowed or refused the same way everywhere.  Ranges are closed intervals.
"""

from dataclasses import dataclass
import math

__all__ = ['Param', 'RUN_PARAMETERS', 'LOOP_FIELDS', 'RUN_FIELDS', 'check_value', 'MAX_STATES',
           'GUARD_POLICIES',
           'MAX_WALL_SECONDS', 'STATE_MESSAGE_BYTES', 'CLOCKS', 'HOSTS', 'LOOP_READERS',
           'ADAPT_MODES', 'LATE_OUTPUTS', 'RELEASES',
           'param', 'finite_number']

#: clocks a run can use
CLOCKS = ('lockstep', 'wall')
#: where a run's nodes run: all on this host, or each in a network namespace of its own
HOSTS = ('local', 'netns')
#: how the loop's receivers (the plant's outputs, the computer's states) read in a wall run:
#: every message, repaired when lost (history depth 5 000); reliable with a history of one (a
#: repair older than what has arrived is not kept); or the newest that arrives (what is lost
#: stays lost); the recorder always reads reliably
LOOP_READERS = ('reliable', 'reliable_newest', 'best_effort')
#: what the stability guard does on ALARM ('' runs no guard); ``fallback:COMPENSATOR`` and
#: ``fallback:auto`` switch the computer's compensator
#: (:class:`~compensators.runconfig.GuardPolicy`)
GUARD_POLICIES = ('', 'warn', 'stop', 'fallback:COMPENSATOR', 'fallback:auto')
#: how the computer's design follows a moving delay (:mod:`compensators.adapt`): not at all
#: (designed once, for the nominal tau), the field's rule, or the exact model's choice
ADAPT_MODES = ('none', 'match', 'model')
#: who times a wall run's release: the computer sends each output tau after its sample (the
#: link's latency adds to the delay), or sends it at once stamped with its due instant and the
#: plant latches it then (a timed hold: latency within the slack is hidden)
RELEASES = ('computer', 'latched')
#: what the plant does with an output that arrives after its due instant: apply it late, or
#: apply only the newest and skip one whose successor is already due (a hold circuit)
LATE_OUTPUTS = ('apply', 'newest')

#: largest run accepted up front: plant state messages (about 250 bytes each with /clock)
MAX_STATES = 2_000_000
#: estimated recorded bytes per plant state message (state + clock, compressed less)
STATE_MESSAGE_BYTES = 250
#: longest wall-clock run accepted up front (seconds)
MAX_WALL_SECONDS = 24 * 3600.0


@dataclass(frozen=True)
class Param:
    """
    One run parameter.

    Attributes
    ----------
    name : str
    kind : {'float', 'int', 'str'}
    default
    lo, hi : float or None
        Closed range for numbers (None: unbounded on that side).
    choices : tuple of str or None
        Allowed values for strings (None: free text).
    text : str
        What it means (also the ROS parameter description).

    """

    name: str
    kind: str
    default: object
    lo: float = None
    hi: float = None
    choices: tuple = None
    text: str = ''

    def describe_range(self):
        """'-1000 .. 0' or 'lockstep, wall' (for messages and tables)."""
        if self.choices:
            return ', '.join(self.choices)
        if self.lo is None and self.hi is None:
            return 'any'
        return f'{_g(self.lo)} .. {_g(self.hi)}'


def _g(v):
    return '-inf' if v is None else f'{v:g}'


RUN_PARAMETERS = (
    Param('mq', 'float', -1.0, -1000.0, 0.0, text='damping derivative M_Q (1/s)'),
    Param('ma', 'float', -1.0, -1.0e6, -1.0e-6, text='stiffness derivative M_alpha (1/s^2)'),
    Param('period', 'float', 2.0 * math.pi / 20.0, 1.0e-6, 1.0e3,
          text='sample period T (problem s)'),
    Param('tau_over_t', 'float', 1.0, 0.0, 50.0, text='computation delay tau as a multiple of T'),
    Param('compensator', 'str', 'delay', text='compensator name (see hybrid --help)'),
    Param('q0', 'float', 0.0, -1.0e6, 1.0e6, text='initial Q (rad/s)'),
    Param('alpha0', 'float', 1.0, -1.0e6, 1.0e6, text='initial alpha (rad)'),
    Param('schedule', 'str', '',
          text="gains against problem time, 'mq=T:V,T:V,...[;ma=...]' ('' for constant gains)"),
    Param('plant', 'str', '',
          text="the plant document as canonical JSON ('' for the paper's pitch loop; see "
               'compensators.plant)'),
    Param('plant_params', 'str', '',
          text="the plant's parameters as a JSON object ('' for the document's values)"),
    Param('excitation', 'str', '',
          text="a known signal driving the loop, as compensators.excite's canonical JSON ('' "
               'for none; a record carries its samples and their SHA-256)'),
    Param('rig', 'str', '',
          text="the test rig's parts between computer and plant (sensor noise, converters, "
               "saturation, force limit) as compensators.rig's canonical JSON ('' for none)"),
    Param('clock', 'str', 'lockstep', choices=CLOCKS,
          text='lockstep (simulated /clock, deterministic) or wall (real timers)'),
    Param('time_scale', 'float', 1.0, 1.0e-3, 1.0e3,
          text='problem seconds per wall second (wall clock)'),
    Param('cycles', 'float', 12.0, 1.0e-3, 1.0e5, text='run length in cycles of wn'),
    Param('fine_steps', 'int', 50, 1, 1000, text='plant steps (state messages) per sample period'),
    Param('overload', 'float', 1.0e4, 1.0e-6, 1.0e12, text='overload limit on |Q| and |alpha|'),
    Param('guard', 'str', '',
          text="stability guard policy on ALARM: '' (no guard), warn (log and record), "
               'stop (end the run cleanly), fallback:COMPENSATOR or fallback:auto (switch the '
               "computer's compensator at the next sample, bumplessly)"),
    Param('hosts', 'str', 'local', choices=HOSTS,
          text='local (every node on this host) or netns (each node in a network namespace of '
               'its own, joined by a bridge: the multi-host path)'),
    Param('link', 'str', '',
          text="faults of the computer-plant link, 'loss=P,outage=T:D,rate=R,dir=D' ('' for "
               'none; needs hosts netns)'),
    Param('loop_reader', 'str', 'reliable', choices=LOOP_READERS,
          text='how the plant reads outputs and the computer states in a wall run: reliable '
               '(every message, repaired when lost), reliable_newest (reliable, history depth '
               '1) or best_effort (what is lost stays lost)'),
    Param('adapt', 'str', 'none', choices=ADAPT_MODES,
          text="how the computer re-designs its law's advance as the realised delay moves: "
               'none, match (tau_hat/T + 1/2) or model (the exact model picks it)'),
    Param('adapt_window', 'int', 20, 4, 1000,
          text='samples per delay-estimation window and between re-designs'),
    Param('guard_every', 'int', 1, 1, 1000,
          text='wall runs: the guard judges every k-th sample (the others only feed its '
               'windows), by design, where it could not keep up with every one'),
    Param('release', 'str', 'computer', choices=RELEASES,
          text='wall runs: computer (it sends each output tau after its sample) or latched '
               '(it sends at once, stamped; the plant applies it at its due instant)'),
    Param('late_output', 'str', 'apply', choices=LATE_OUTPUTS,
          text='wall runs: an output arriving after its due instant is applied late (apply) '
               'or, once its successor is due, skipped (newest)'),
)

_BY_NAME = {p.name: p for p in RUN_PARAMETERS}
#: fields of LoopConfig.to_dict / RunConfig.to_dict, in table order
LOOP_FIELDS = ('mq', 'ma', 'period', 'tau_over_t', 'compensator', 'q0', 'alpha0', 'schedule',
               'plant', 'plant_params', 'excitation', 'rig')
RUN_FIELDS = LOOP_FIELDS + ('clock', 'time_scale', 'cycles', 'fine_steps', 'overload', 'guard',
                            'hosts', 'link', 'loop_reader', 'adapt', 'adapt_window', 'release',
                            'late_output', 'guard_every')


def param(name):
    """Return the :class:`Param` called ``name``."""
    return _BY_NAME[name]


def finite_number(label, value, lo=None, hi=None, error=ValueError):
    """``value`` as a finite float within ``lo .. hi``; ``error`` with one line otherwise."""
    if isinstance(value, bool):
        raise error(f'{label} must be a number, got {value!r}')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f'{label} must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise error(f'{label} must be finite, got {value!r}')
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise error(f'{label} must be in {_g(lo)} .. {_g(hi)}, got {value!r}')
    return v


def check_value(name, value, label=None, error=ValueError):
    """
    Validate ``value`` for parameter ``name`` and return it converted.

    Raises ``error`` (a ValueError subclass) with one line naming the value and the range.
    """
    p = _BY_NAME[name]
    label = label or name
    if p.kind == 'str':
        if not isinstance(value, str):
            raise error(f'{label} must be text, got {value!r}')
        if p.choices and value not in p.choices:
            raise error(f'{label} must be one of {p.describe_range()}, got {value!r}')
        return value
    v = finite_number(label, value, error=error)
    if p.kind == 'int':
        if v != int(v):
            raise error(f'{label} must be an integer {p.describe_range()}, got {value!r}')
        v = int(v)
    if (p.lo is not None and v < p.lo) or (p.hi is not None and v > p.hi):
        raise error(f'{label} must be in {p.describe_range()}, got {value!r}')
    return v
