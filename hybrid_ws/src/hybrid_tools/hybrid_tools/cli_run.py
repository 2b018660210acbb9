"""Distributed-run subcommands of ``hybrid``: run (and, with the analysis, more)."""

import json
import math
import os

from .cli import _float, loop_config_from_args
from .errors import ToolError, UsageError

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


def _check_out(path, suffix='.mcap'):
    if not path.endswith(suffix):
        raise UsageError(f'--out must name a {suffix} file, got {path!r}')
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        try:
            os.makedirs(d, exist_ok=True)
        except OSError as e:
            raise UsageError(f'--out directory {d} cannot be created: {e.strerror}') from None
    if os.path.isdir(path):
        raise UsageError(f'--out is a directory: {path}')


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
    run = run_config_from_args(args)
    _check_out(args.out)
    try:
        s = run_loop(run, args.out)
    except RunFailed as e:
        raise RunError(str(e)) from None
    _enrich(s)
    if args.json:
        print(json.dumps(s))
    else:
        print_summary(s)
    return 0


class RunError(ToolError):
    """A run that started but failed (exit status 1)."""


def _enrich(s):
    """Add realised timing and overload instant from the recording itself."""
    from .recording import RecordingError, read_recording
    try:
        rec = read_recording(s['file'])
    except RecordingError:
        return
    from .analysis import timing
    s['timing'] = timing(rec)
    for st in rec.status:
        if st.get('state') == 'overload':
            s['overload_at'] = st.get('t')
    s['messages'] = rec.counts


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
