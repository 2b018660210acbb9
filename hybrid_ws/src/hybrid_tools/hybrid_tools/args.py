"""
Options, validators and the configuration a command builds from its arguments.

Every check here ends in :class:`~hybrid_tools.errors.UsageError` (one line, exit 2) before
anything runs; the ranges themselves live in :mod:`compensators.params`.
"""

import argparse
import math
import os
import re

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.adapt import ADAPT_MODES, ADAPT_WINDOW
from compensators.compensator import COMPENSATOR_HELP
from compensators.excite import EXCITE_HELP
from compensators.params import CLOCKS, HOSTS, LATE_OUTPUTS, LOOP_READERS, RELEASES
from compensators.plant import PRESETS
from compensators.rig import RIG_HELP
from hybrid_common.files import check_output, check_result, OutputError, probe_writable

from .errors import UsageError
from .netns import netns_unavailable
from .plantfile import load_plant, parse_sets
from .supervise import STALL_RANGE, STALL_TIMEOUT

__all__ = ['add_campaign_options', 'add_grid_options', 'add_loop_options', 'add_run_options',
           'campaign_out', 'check_out_dir', 'check_png', 'check_recording_out', 'check_results',
           'loop_config_from_args', 'model_config_from_args', 'mq_list', 'number', 'one_line',
           'parse_grid', 'Parser', 'run_config_from_args', 'scheduler_address',
           'stall_timeout']

#: most points a sweep grid may have
MAX_GRID_POINTS = 500


#: a value that starts with '-' but is numbers, not an option: -1, -0.2,-1.0, -2:-0.2:4, -1e-3
_NEGATIVE_VALUES = re.compile(r'^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?([,:;][-+]?[\d.eE+-]*)*$')


class Parser(argparse.ArgumentParser):
    """
    An argument parser whose errors are a :class:`UsageError` (exit 2, one line).

    A word that starts with ``-`` and is made of numbers (``--mqs -0.2,-1.0``, ``--values
    -2:-0.2:4``) is taken as a value, the way users type it; argparse alone takes only a single
    negative number so (no option of this tool looks like a number).  An option is given in
    full: an abbreviation is an unknown argument, not a guess.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault('allow_abbrev', False)     # --conf is not --config: no guessing
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUES

    def error(self, message):
        raise UsageError(one_line(message))


#: characters a message never prints raw: control characters (newlines and ANSI escapes too)
_CONTROL = re.compile(r'[\x00-\x1f\x7f-\x9f]')
#: the longest error line (a value of 200 000 characters is named, not printed whole)
MAX_MESSAGE = 1000


def one_line(text):
    """
    Return ``text`` as one printable line of :data:`MAX_MESSAGE` characters at most.

    Every control character is written as its Python escape (a newline as backslash-n, the
    escape character as backslash-x1b), so no value a user or a file gives can start a line
    of its own or move the cursor or colour the terminal, whatever message names it.
    """
    text = _CONTROL.sub(lambda m: repr(m.group())[1:-1], str(text))
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE - 3] + '...'


def number(name):
    """Argparse type: a finite float, named ``name`` in the error."""
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{name} must be a number, got {text!r}') from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f'{name} must be finite, got {text!r}')
        return v
    conv.numeric = True     # a run file gives it as a YAML number (hybrid_tools.runfile)
    return conv


def _loop_group(p, mq_default):
    g = p.add_argument_group('loop')
    g.add_argument('--plant', default=None, metavar='NAME|FILE',
                   help=f'the plant: a preset ({", ".join(PRESETS)}; default pitch, the '
                        "paper's loop) or a YAML plant file")
    g.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='a plant parameter (another plant than pitch; repeatable)')
    g.add_argument('--mq', type=number('--mq'), default=mq_default,
                   help='damping derivative M_Q (<= 0), e.g. -0.2, -1.0, -2.0 (the pitch '
                        'plant; required unless --schedule gives it)')
    g.add_argument('--ma', type=number('--ma'), default=None, help='M_alpha (< 0), default -1')
    return g


def _loop_rest(g):
    g.add_argument('--tau-over-t', type=number('--tau-over-t'), default=None,
                   help='computation delay tau/T (default 1, or 0 for ideal)')
    g.add_argument('--compensator', '-c', default='delay', help=COMPENSATOR_HELP)
    g.add_argument('--alpha0', type=number('--alpha0'), default=None,
                   help="the pitch plant's initial alpha (rad, default 1); another plant "
                        "starts from its document's initial: state")
    g.add_argument('--q0', type=number('--q0'), default=None,
                   help="the pitch plant's initial Q (rad/s, default 0)")
    g.add_argument('--schedule', default='',
                   help='gains and delay against problem time, piecewise linear: '
                        "'mq=T:V,T:V,...' (and ';ma=...', ';tau=...' in periods), e.g. "
                        "'mq=0:-0.2,40:-0.2,80:-1.0' or 'tau=0:1,10:1,60:2'")
    g.add_argument('--excite', default='', metavar='SPEC',
                   help=EXCITE_HELP + " (where it enters: the plant document's excitation)")
    g.add_argument('--rig', default='', metavar='SPEC', help=RIG_HELP)
    g.add_argument('--json', action='store_true', help='machine-readable output')


def add_loop_options(p, mq_default=None):
    """Add the options every analysis and run command shares (one rate: -N or -T)."""
    g = _loop_group(p, mq_default)
    rate = g.add_mutually_exclusive_group()
    rate.add_argument('--samples-per-cycle', '-N', type=number('--samples-per-cycle'),
                      help='samples per cycle N = 2 pi / (wn T)')
    rate.add_argument('--period', '-T', type=number('--period'), help='sample period T (s)')
    _loop_rest(g)


def add_campaign_options(p, what):
    """Add the options of a campaign of runs (``sweep``, ``ensemble``): where they run."""
    p.add_argument('--jobs', type=int, default=None, help='runs at once (default: cores)')
    p.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                   help=f'run the {what} on a Dask cluster (workers started with '
                        'scripts/hybrid-worker); without it they run here')
    p.add_argument('--no-fetch', action='store_true',
                   help='with --scheduler: leave the recordings on the workers (only the '
                        'results come back)')
    p.add_argument('--fresh-processes', action='store_true',
                   help='start new loop processes for every run (default: each of the runs '
                        'at once keeps its processes from run to run)')


def campaign_out(args, files, make=True):
    """
    Check a campaign's ``--jobs`` and ``--out``; return (out, its runs/ folder).

    ``files`` are the result files beside runs/: existing ones are refused without --force.
    Unless ``make`` is false, the runs/ folder is made (false: checked, nothing made).
    """
    if args.jobs is not None and not 1 <= args.jobs <= 16:
        raise UsageError(f'--jobs must be 1..16, got {args.jobs}')
    stall_timeout(args)                 # every campaign option is checked before a folder
    scheduler_address(args.scheduler)   # is made
    out = args.out
    runs_dir = os.path.join(out, 'runs')
    check_results([os.path.join(out, name) for name in files], args.force)
    if not make:
        if os.path.exists(runs_dir) and not os.path.isdir(runs_dir):
            raise UsageError(f'--out {runs_dir} exists and is not a directory')
        check_makeable(runs_dir, '--out')
        return out, runs_dir
    check_out_dir(runs_dir, '--out')
    return out, runs_dir


def scheduler_address(text):
    """Check a ``--scheduler`` address (tcp://HOST:PORT); None without one."""
    if text is None:
        return None
    scheme, sep, rest = text.partition('://')
    host, _, port = rest.rpartition(':')
    if not sep or scheme not in ('tcp', 'tls') or not host or not port.isdigit() \
            or len(port) > 5 or not 0 < int(port) < 65536:
        raise UsageError(f'--scheduler takes tcp://HOST:PORT (a Dask scheduler), got '
                         f'{text!r:.80}')
    return text


def add_grid_options(p):
    """Add the loop options of a sweep: a grid of samples per cycle instead of one rate."""
    g = _loop_group(p, None)
    g.add_argument('--samples-per-cycle', '-N', dest='grid', required=True,
                   help='grid START:STOP[:STEP] or a list, e.g. 8:30:1')
    _loop_rest(g)
    p.set_defaults(samples_per_cycle=None, period=None)


def add_run_options(p):
    """Add the options of a distributed run (length, clock, fine steps, supervision, output)."""
    g = p.add_argument_group('run')
    g.add_argument('--config', metavar='RUN.yaml',
                   help='read the options of the run from a YAML file (keys: the long options '
                        'without dashes; options given here win)')
    length = g.add_mutually_exclusive_group()
    length.add_argument('--cycles', type=number('--cycles'), default=None,
                        help='run length in cycles of wn (default 12)')
    length.add_argument('--problem-time', type=number('--problem-time'), default=None,
                        help='run length in problem seconds (instead of --cycles)')
    g.add_argument('--clock', choices=CLOCKS, default='lockstep')
    g.add_argument('--time-scale', type=number('--time-scale'), default=1.0,
                   help='problem seconds per wall second (wall clock)')
    g.add_argument('--fine-steps', type=int, default=50,
                   help='plant state messages per sample period (default 50: step T/50)')
    g.add_argument('--overload', type=number('--overload'), default=1.0e4,
                   help='overload limit on the magnitude of every reported state (the pitch '
                        "plant's Q and alpha; default 1e4)")
    g.add_argument('--stall-timeout', type=number('--stall-timeout'), default=None,
                   help=f'wall seconds a process may go without progress '
                        f'(default {STALL_TIMEOUT:g})')
    g.add_argument('--guard', nargs='?', const='warn', default='', metavar='POLICY',
                   help='run the stability guard beside the loop; POLICY on ALARM: warn '
                        '(default: log and record), stop (end the run cleanly), '
                        'fallback:COMPENSATOR or fallback:auto (switch the computer to that '
                        'compensator, or to the one the exact model gives the largest margin, '
                        'at the next sample, bumplessly)')
    g.add_argument('--adapt', choices=ADAPT_MODES, default='none',
                   help='how the computer re-designs its law as the realised delay moves: '
                        'none (default: designed once, for the nominal tau), match (the '
                        'advance follows the estimate: tau/T + 1/2) or model (the exact '
                        "model's most accurate design that stays stable); for linear, "
                        'quadratic, munroe and input')
    g.add_argument('--adapt-window', type=int, default=ADAPT_WINDOW, metavar='N',
                   help=f'samples per delay-estimation window and between re-designs '
                        f'(default {ADAPT_WINDOW})')
    g.add_argument('--guard-every', type=int, default=1, metavar='K',
                   help='wall clock with --guard: a verdict on every K-th sample only, the '
                        'others feed its windows (for rates where it cannot judge each one)')
    g.add_argument('--release', choices=RELEASES, default='computer',
                   help='wall clock: computer (default: the computer sends each output tau '
                        "after its sample; the link's latency adds to the delay) or latched "
                        '(it sends at once, stamped with the due instant, and the plant applies '
                        'it exactly then: a timed hold)')
    g.add_argument('--late-output', choices=LATE_OUTPUTS, default='apply',
                   help='wall clock: an output that arrives after its due instant is applied '
                        'late (apply, default) or, once its successor is due, skipped (newest: '
                        'what a hold circuit does)')
    g.add_argument('--hosts', choices=HOSTS, default='local',
                   help='local (default: every node on this host) or netns (each node in a '
                        'network namespace of its own, joined by a bridge; needs root)')
    g.add_argument('--link', default='', metavar='FAULTS',
                   help="faults of the computer-plant link with --hosts netns: 'loss=P' "
                        "(percent), 'outage=T:D' (down at T s after the first state, for D s), "
                        "'rate=R' (bits/s, kbit/mbit), 'delay=D' and 'jitter=J' (s or ms; "
                        "'delay=T:D/T:D/...' drifts, T in s after the first message), "
                        "'dir=both|to_plant|to_computer'; comma-separated")
    g.add_argument('--loop-reader', choices=LOOP_READERS, default='reliable',
                   help='wall clock: how the plant reads outputs and the computer states: '
                        'reliable (default: every message, repaired when lost) or best_effort '
                        '(what is lost stays lost; the recorder still reads reliably)')
    g.add_argument('--force', action='store_true',
                   help='replace an existing output (never the target of a symlink)')


def loop_config_from_args(args, need_rate=True, default_n=20.0):
    """Build the :class:`LoopConfig` the loop options describe."""
    n, t = args.samples_per_cycle, args.period
    spec = load_plant(getattr(args, 'plant', None))
    if n is None and t is None and spec.doc.get('period') is None:
        # without a rate, a plant document's period is the sample period (LoopConfig.make)
        if need_rate:
            raise UsageError('give --samples-per-cycle N or --period T (or a plant document '
                             'with a period)')
        n = default_n
    params = parse_sets(getattr(args, 'set', None))
    if not spec.is_pitch:
        try:
            return LoopConfig.make(args.mq, args.ma, samples_per_cycle=n, period=t,
                                   tau_over_t=args.tau_over_t, compensator=args.compensator,
                                   q0=args.q0, alpha0=args.alpha0, schedule=args.schedule,
                                   plant=spec, plant_params=params,
                                   excitation=getattr(args, 'excite', '') or None,
                                   rig=getattr(args, 'rig', '') or None)
        except ConfigError as e:
            raise UsageError(str(e)) from None
    if params:
        raise UsageError('--set is for plant parameters; the pitch plant takes --mq and --ma')
    if args.mq is None and 'mq=' not in args.schedule:
        raise UsageError('the following arguments are required: --mq (or give it in --schedule)')
    try:
        return LoopConfig.make(args.mq, args.ma, samples_per_cycle=n, period=t,
                               tau_over_t=args.tau_over_t, compensator=args.compensator,
                               q0=args.q0, alpha0=args.alpha0,
                               schedule=args.schedule,
                               excitation=getattr(args, 'excite', '') or None,
                               rig=getattr(args, 'rig', '') or None)
    except ConfigError as e:
        raise UsageError(str(e)) from None


def model_config_from_args(args, command, **kwargs):
    """
    Build the loop of a command of the exact model, refusing what that model cannot hold.

    The model is one linear, time-invariant loop: a rig (noise, converters, saturation) and
    a schedule (gains or delay moving in time) are for runs, so either is a usage error here
    rather than silently left out.  ``kwargs`` as for :func:`loop_config_from_args`.
    """
    cfg = loop_config_from_args(args, **kwargs)
    if cfg.rig is not None:
        raise UsageError(f'--rig is for runs (hybrid run): {command} is the exact linear model, '
                         "which cannot include the rig's noise, converters or saturation")
    if cfg.schedule is not None:
        values = '--tau-over-t, --mq and --ma' if cfg.is_pitch else '--tau-over-t'
        raise UsageError(f'--schedule is for runs (hybrid run): {command} is the exact model of '
                         f"one time-invariant loop; give that loop's values ({values})")
    return cfg


def run_config_from_args(args):
    """Build the :class:`RunConfig` the loop and run options describe."""
    loop = loop_config_from_args(args)
    cycles = 12.0 if args.cycles is None else args.cycles
    if args.problem_time is not None:
        if args.problem_time <= 0:
            raise UsageError(f'--problem-time must be > 0, got {args.problem_time!r}')
        cycles = args.problem_time * loop.wn / (2.0 * math.pi)
    try:
        run = RunConfig(loop=loop, clock=args.clock, time_scale=args.time_scale,
                        cycles=cycles, fine_steps=args.fine_steps, overload=args.overload,
                        guard=args.guard, hosts=args.hosts, link=args.link,
                        loop_reader=args.loop_reader, adapt=args.adapt,
                        adapt_window=args.adapt_window, release=args.release,
                        late_output=args.late_output, guard_every=args.guard_every)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    why = netns_unavailable() if run.hosts == 'netns' else None
    if why:
        raise UsageError(f'--hosts netns {why}')
    return run


def stall_timeout(args):
    """Return the ``--stall-timeout`` in seconds (default :data:`STALL_TIMEOUT`)."""
    v = STALL_TIMEOUT if args.stall_timeout is None else args.stall_timeout
    lo, hi = STALL_RANGE
    if not lo <= v <= hi:
        raise UsageError(f'--stall-timeout must be {lo:g} .. {hi:g} s, got {v!r}')
    return v


def mq_list(text, option='--mqs'):
    """Comma-separated M_Q values; each finite and <= 0."""
    try:
        mqs = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise UsageError(f'{option} must be a comma-separated list of numbers, '
                         f'got {text!r}') from None
    if not mqs:
        raise UsageError(f'{option} must name at least one M_Q')
    for mq in mqs:
        if not math.isfinite(mq) or mq > 0:
            raise UsageError(f'{option} values must be finite and <= 0, got {mq!r}')
    return mqs


def parse_grid(text):
    """
    Samples-per-cycle grid: '8:30:1' -> [8, 9, ..., 30]; '10,12.5,20' -> a list.

    Raises
    ------
    ValueError
        Not a grid, a point below 2 samples/cycle, or more than 500 points.

    """
    if ':' in text:
        parts = text.split(':')
        if len(parts) not in (2, 3):
            raise ValueError(f'grid {text!r}: use START:STOP[:STEP]')
        a, b = float(parts[0]), float(parts[1])
        st = float(parts[2]) if len(parts) == 3 else 1.0
        if not all(math.isfinite(v) for v in (a, b, st)) or st <= 0 or b < a:
            raise ValueError(f'grid {text!r}: need START <= STOP and STEP > 0')
        span = (b - a) / st                          # inf for a step like 5e-324
        if not math.isfinite(span) or span + 1 > MAX_GRID_POINTS:
            raise ValueError(f'grid {text!r}: more than {MAX_GRID_POINTS} points')
        n = int(math.floor(span + 1e-9)) + 1
        if n > MAX_GRID_POINTS:
            raise ValueError(f'grid {text!r}: {n} points is more than {MAX_GRID_POINTS}')
        vals = [a + i * st for i in range(n)]
    else:
        vals = [float(v) for v in text.split(',') if v.strip()]
        if len(vals) > MAX_GRID_POINTS:
            raise ValueError(f'grid {text!r:.60}...: {len(vals)} points is more than '
                             f'{MAX_GRID_POINTS}')
    if len(set(vals)) != len(vals):
        raise ValueError(f'grid {text!r}: a point is given twice')
    if not vals or any(not math.isfinite(v) or v < 2 for v in vals):
        raise ValueError(f'grid {text!r}: samples per cycle must be finite and >= 2')
    return vals


def check_png(path, option, force=False):
    """Check a PNG path: its directory exists and is writable, no file there unless force."""
    if not path.lower().endswith('.png'):
        raise UsageError(f'{option} must name a .png file, got {path!r}')
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UsageError(f'{option} directory does not exist: {d}')
    check_results([path], force, option)
    try:
        probe_writable(d)
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None


def check_results(paths, force, option='--out'):
    """
    Refuse, before anything runs, results that would replace files (unless ``force``).

    A command writes its tables, JSON and figures with :func:`hybrid_common.files.
    write_result` (whole or not at all); this check makes it say so up front, not after the
    work.
    """
    for path in paths:
        if os.path.isdir(os.path.dirname(os.path.abspath(path))):
            try:
                check_result(path, force)
            except OutputError as e:
                raise UsageError(f'{option}: {e}') from None


def check_makeable(path, option):
    """
    Check, making nothing, that directory ``path`` exists or could be made and written in.

    The nearest part of it that exists must be a directory this process can write in.
    """
    d = os.path.abspath(path)
    while not os.path.lexists(d):
        d = os.path.dirname(d)
    if not os.path.isdir(d):
        raise UsageError(f'{option} directory {path} cannot be created: {d} is not a directory')
    try:
        probe_writable(d)
    except OutputError as e:
        raise UsageError(f'{option} directory {path} cannot be created: {e}') from None


def check_out_dir(path, option):
    """Check a directory: it exists or can be made, and can be written in."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f'{option} {path} exists and is not a directory')
    try:
        os.makedirs(path, exist_ok=True)
        probe_writable(path)
    except OSError as e:
        raise UsageError(f'{option} {path} cannot be created: {e.strerror}') from None
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None


def check_recording_out(path, suffix='.mcap', force=False, option='--out', make=True):
    """
    Check a recording path: writable, and replacing no recording (unless ``force``).

    Makes its folder, unless ``make`` is false (then only what can be said without it).
    """
    if not path.endswith(suffix):
        raise UsageError(f'{option} must name a {suffix} file, got {path!r}')
    d = os.path.dirname(os.path.abspath(path))
    if not make:
        if os.path.lexists(path) or os.path.isdir(d):
            try:
                check_output(path, force)
            except OutputError as e:
                raise UsageError(f'{option}: {e}') from None
        else:
            check_makeable(d, option)
        return
    if not os.path.isdir(d):
        try:
            os.makedirs(d, exist_ok=True)
        except OSError as e:
            raise UsageError(f'{option} directory {d} cannot be created: {e.strerror}') from None
    try:
        check_output(path, force)
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None
