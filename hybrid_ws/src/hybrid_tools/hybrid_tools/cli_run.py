"""Distributed-run subcommands of ``hybrid``: run (and, with the analysis, more)."""

import json
import math

from .cli import _float, loop_config_from_args
from .errors import ToolError, UsageError
from .paths import check_recording_out

__all__ = ['register', 'run_config_from_args']


def add_run_options(p):
    g = p.add_argument_group('run')
    length = g.add_mutually_exclusive_group()
    length.add_argument('--cycles', type=_float('--cycles'), default=None,
                        help='run length in cycles of wn (default 12)')
    length.add_argument('--problem-time', type=_float('--problem-time'), default=None,
                        help='run length in problem seconds (instead of --cycles)')
    g.add_argument('--clock', choices=('lockstep', 'wall'), default='lockstep')
    g.add_argument('--time-scale', type=_float('--time-scale'), default=1.0,
                   help='problem seconds per wall second (wall clock)')
    g.add_argument('--fine-steps', type=int, default=50,
                   help='plant state messages per sample period (default 50: step T/50)')
    g.add_argument('--overload', type=_float('--overload'), default=1.0e4,
                   help='overload limit on |Q| and |alpha| (default 1e4)')
    g.add_argument('--stall-timeout', type=_float('--stall-timeout'), default=None,
                   help='wall seconds a process may go without progress (default 60)')
    g.add_argument('--force', action='store_true',
                   help='replace an existing output (never the target of a symlink)')


def run_config_from_args(args):
    from compensators import ConfigError, RunConfig
    loop = loop_config_from_args(args)
    cycles = 12.0 if args.cycles is None else args.cycles
    if args.problem_time is not None:
        if args.problem_time <= 0:
            raise UsageError(f'--problem-time must be > 0, got {args.problem_time!r}')
        cycles = args.problem_time * loop.wn / (2.0 * math.pi)
    try:
        return RunConfig(loop=loop, clock=args.clock, time_scale=args.time_scale,
                         cycles=cycles, fine_steps=args.fine_steps, overload=args.overload)
    except ConfigError as e:
        raise UsageError(str(e)) from None


def stall_timeout(args):
    from .run import STALL_TIMEOUT
    v = STALL_TIMEOUT if args.stall_timeout is None else args.stall_timeout
    if not 1.0 <= v <= 86400.0:
        raise UsageError(f'--stall-timeout must be 1 .. 86400 s, got {v!r}')
    return v


def print_summary(s, rec=None):
    print(f'recording: {s["file"]}')
    print(f'outcome: {s["outcome"]}   wall time {s["wall_seconds"]:.2f} s   ROS domain {s["domain"]}')
    if s.get('messages'):
        print('messages: ' + ', '.join(f'{k} {v}' for k, v in sorted(s['messages'].items())))
    t = s.get('timing') or {}
    T, tau = s['config']['period'], s['config']['period'] * s['config']['tau_over_t']
    for name, nom in (('period', T), ('delay', tau)):
        st = t.get(name)
        if st:
            print(f'realised {name}: mean {st["mean"]:.6g} s (nominal {nom:.6g}), p99 {st["p99"]:.6g}, '
                  f'max {st["max"]:.6g}')
    if t:
        print(f'overruns {t.get("overruns", 0)}, missed {t.get("missed", 0)}, stale {t.get("stale", 0)}, '
              f'messages lost {t.get("lost", 0)}, reordered {t.get("reordered", 0)}')
    if s.get('overload_at') is not None:
        print(f'OVERLOAD at problem time {s["overload_at"]:.6g} s')


def cmd_run(args):
    from .run import RunFailed, run_loop
    from hybrid_common.files import OutputError
    run = run_config_from_args(args)
    check_recording_out(args.out, force=args.force)
    try:
        s = run_loop(run, args.out, force=args.force, stall_timeout=stall_timeout(args))
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    except RunFailed as e:
        raise RunError(str(e)) from None
    s.pop('recording', None)
    if args.json:
        print(json.dumps(s))
    else:
        print_summary(s)
    return 0


class RunError(ToolError):
    """A run that started but failed (exit status 1)."""


def register(sub, add_loop_options):
    p = sub.add_parser('run', help='run the distributed loop (plant, computer, recorder processes)')
    add_loop_options(p)
    add_run_options(p)
    p.add_argument('--out', required=True, help='MCAP file to write, e.g. runs/case3.mcap')
    p.set_defaults(func=cmd_run)
    try:
        from . import cli_analysis
        cli_analysis.register(sub, add_loop_options, add_run_options)
    except ImportError:
        pass
