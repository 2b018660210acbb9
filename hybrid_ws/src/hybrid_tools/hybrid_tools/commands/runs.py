"""Distributed-run commands: ``run``, ``sweep`` (a grid of runs), ``ensemble``, ``params``."""

import json
import math
import os
import sys

from compensators import ConfigError
from hybrid_common.files import check_output, OutputError, write_text
from hybrid_common.live import (check_viewers, DEFAULT_HOST, DEFAULT_PORT, format_address,
                                LiveError, MAX_VIEWERS, MAX_WAIT, servable, VIEWERS_RANGE)

from ..analysis import timing_counts
from ..args import (add_campaign_options, add_grid_options, add_loop_options, add_run_options,
                    campaign_out, check_recording_out, check_results, parse_grid,
                    run_config_from_args, scheduler_address, stall_timeout)
from ..campaign import (CampaignInterrupted, failure_summary, interpolated_limit, point_path,
                        run_points, run_sweep, sweep_runs, sweep_table)
from ..capacity import (cached_probe, CapacityError, check_capacity, MODES as CAPACITY_MODES,
                        PROBE_BELOW, probed, ProbeError)
from ..ensemble import (BENCHMARK_PERTURBATIONS, ensemble_path, ensemble_points, ensemble_runs,
                        ensemble_stats, ensemble_table, EnsembleError, parse_perturbations)
from ..errors import ToolError, UsageError
from ..figures import sweep_figure
from ..launch import run_loop, write_params
from ..meter import status

__all__ = ['print_summary', 'register', 'SWEEP_FILES', 'ENSEMBLE_FILES']

#: the result files of a sweep beside its runs/ folder
SWEEP_FILES = ('sweep.md', 'sweep.json', 'sweep.png')
#: the result files of an ensemble beside its runs/ folder
ENSEMBLE_FILES = ('ensemble.md', 'ensemble.json')


def print_summary(s):
    """Print a run's summary (the dict :func:`~hybrid_tools.launch.run_loop` returns)."""
    print(f'recording: {s["file"]}')
    print(f'outcome: {s["outcome"]}   wall time {s["wall_seconds"]:.2f} s   '
          f'ROS domain {s["domain"]}')
    if s.get('messages'):
        print('messages: ' + ', '.join(f'{k} {v}' for k, v in sorted(s['messages'].items())))
    t = s.get('timing') or {}
    T, tau = s['config']['period'], s['config']['period'] * s['config']['tau_over_t']
    for name, nom in (('period', T), ('delay', tau)):
        st = t.get(name)
        if st:
            print(f'realised {name}: mean {st["mean"]:.6g} s (nominal {nom:.6g}), '
                  f'p99 {st["p99"]:.6g}, max {st["max"]:.6g}')
    if t:
        print(timing_counts(t))
    for e in s.get('fault_effects') or []:
        print(f'link faults: {e}')
    if s.get('live'):
        print(f'live view: {s["live"]["line"]}')
    lim = s.get('force_limit')
    if s.get('overload_at') is not None and lim:
        print(f'FORCE LIMIT at problem time {s["overload_at"]:.6g} s: measured force '
              f'{lim["force"]:.4g} beyond the rig\'s limit {lim["limit"]:g} (the interlock '
              'stopped the run)')
    elif s.get('overload_at') is not None:
        print(f'OVERLOAD at problem time {s["overload_at"]:.6g} s')


def cmd_run(args):
    """Run the distributed loop once and print its summary."""
    run = run_config_from_args(args)
    live, viewers = '', MAX_VIEWERS
    for given, name in ((args.live_viewers, '--live-viewers'), (args.live_wait, '--live-wait')):
        if given is not None and args.live is None:
            raise UsageError(f'{name} is for --live')
    live_wait = 0.0 if args.live_wait is None else args.live_wait
    if args.live is not None:
        try:
            host, port = servable(args.live)  # before anything starts
            if args.live_viewers is not None:
                viewers = check_viewers(args.live_viewers)
        except LiveError as e:
            raise UsageError(str(e)) from None
        if not (math.isfinite(live_wait) and 0 <= live_wait <= MAX_WAIT):
            raise UsageError(f'--live-wait must be 0..{MAX_WAIT:g} s (the nodes wait 60 s for '
                             f'each other at start), got {live_wait!r}')
        live = format_address(host, port)
    check_recording_out(args.out, force=args.force, make=False)
    stall_timeout(args)
    cap = capacity(args, [run])                       # measured: after every cheap refusal
    check_recording_out(args.out, force=args.force)   # makes its folder: after every refusal
    if live:
        print(f'live view: ws://{live} (open it in Foxglove or Lichtblick; the layout is '
              'docs/foxglove-layout.json)', flush=True)
    how = (f'wall clock: {run.wall_seconds:.4g} s of wall time' if run.clock == 'wall' else
           'lockstep: as fast as the processes go')
    status(f'run: {run.n_samples} samples, {run.t_end:.4g} s of problem time ({how}), '
           f'recording {args.out}')
    try:
        s = run_loop(run, args.out, force=args.force, stall_timeout=stall_timeout(args),
                     live=live, live_wait=live_wait, live_viewers=viewers)
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    s.pop('recording', None)
    if cap:
        s['capacity'] = cap[0]
    if args.json:
        print(json.dumps(s))
    else:
        print_summary(s)
    return 0


def capacity(args, runs, names=None):
    """
    Measure the capacity of each distinct wall run among ``runs`` before any starts.

    Refuses (exit 2) a run the machine cannot hold under ``--capacity check``, naming it
    (``names[i]`` for run i: a sweep's point, an ensemble's plant and compensator); prints
    the estimate of each distinct run measured, and its warning, to stderr.  The round trip
    is probed once per wall period; the plant's steps and the guard's verdicts are timed for
    each distinct plant, compensator and guard.  Returns the estimates (plain data).
    """
    seen, out = set(), []
    if getattr(args, 'scheduler', None) and args.capacity != 'off':
        status("capacity not measured: the runs go to the cluster's workers, not this machine")
        return out
    measure = cached_probe(lambda: status('measuring the capacity of this machine (DDS round '
                                          'trip, CPU per message)'))
    for i, run in enumerate(runs):
        key = (run.loop.period / run.time_scale, run.loop.tau_over_t, run.fine_steps,
               run.release, run.guard, run.guard_every, run.loop.plant.name,
               run.loop.compensator.spec)
        name = f'{names[i]}: ' if names else ''
        try:
            if key in seen or not probed(run, args.capacity):
                continue
            seen.add(key)
            cap = check_capacity(run, args.capacity, measure=measure)
        except CapacityError as e:
            raise UsageError(f'{name}{e}') from None
        except ProbeError as e:
            raise ToolError(f'{e} (--capacity off starts the run without it)') from None
        if cap is not None:
            head = 'warning: ' if cap.verdict != 'holds' else ''
            anyway = ' (--capacity warn: running it anyway)' if cap.refuse else ''
            print(f'hybrid: {head}{name}{cap.line()}{anyway}', file=sys.stderr, flush=True)
            out.append(dict(cap.as_dict(), run=names[i] if names else None))
    return out


def _check_existing(paths, force, made=False):
    """
    Refuse recordings a campaign would replace, before anything runs (unless ``force``).

    Before the folders are made (``made`` false) only what is there can be refused: a file
    where a recording or its folder would go.
    """
    try:
        for path in paths:
            d = os.path.dirname(path)
            if made or os.path.isdir(d):
                check_output(path, force)
            elif os.path.lexists(d):
                raise OutputError(f'{d} exists and is not a directory')
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None


def cmd_sweep(args):
    """Run the loop over a grid of samples per cycle; write table, JSON and figure."""
    try:
        grid = parse_grid(args.grid)
    except ValueError as e:
        raise UsageError(f'--samples-per-cycle: {e}') from None
    args.samples_per_cycle, args.period = grid[0], None
    base = run_config_from_args(args)
    try:
        runs = sweep_runs(base, grid)              # every point checked before any starts
    except ConfigError as e:
        raise UsageError(str(e)) from None
    _, runs_dir = campaign_out(args, SWEEP_FILES, make=False)  # cheap refusals first
    # the files the runs write (a run's own samples per cycle, which may differ from the
    # grid's text in the last digit), checked where the folder is there already
    paths = [point_path(runs_dir, r.loop.samples_per_cycle) for r in runs]
    _check_existing(paths, args.force)
    caps = capacity(args, runs, [f'-N {n:g}' for n in grid])
    out, runs_dir = campaign_out(args, SWEEP_FILES)
    _check_existing(paths, args.force, made=True)
    scheduler = _scheduler(args.scheduler)
    stopped = None
    try:
        results, secs = run_sweep(base, grid, runs_dir, jobs=args.jobs, progress=not args.json,
                                  force=args.force, stall_timeout=stall_timeout(args),
                                  scheduler=scheduler, fetch=not args.no_fetch,
                                  reuse=not args.fresh_processes)
    except CampaignInterrupted as e:
        # the table of what finished, marked partial; then the interruption's exit status
        results, secs, stopped = [r for r in e.results if r is not None], e.seconds, e.why
    md, meas, al = sweep_table(base, results)
    if stopped:
        md += (f'\n\nPARTIAL: stopped by {stopped} after {len(results)} of {len(grid)} points '
               '(the others did not run)')
    try:
        write_text(os.path.join(out, 'sweep.md'), md + '\n', args.force)
        write_text(os.path.join(out, 'sweep.json'), json.dumps(
            {'results': results, 'measured_limit': meas, 'analytic_limit': al,
             'measured_limit_interpolated': interpolated_limit(results), 'seconds': secs,
             'config': base.to_dict(), 'partial': bool(stopped), 'points': len(grid),
             'capacity': caps}),
            args.force)
        sweep_figure(base, results, os.path.join(out, 'sweep.png'))
    except OutputError as e:
        raise ToolError(str(e)) from None
    if args.json:
        print(json.dumps({'measured_limit': meas, 'analytic_limit': al, 'seconds': secs,
                          'measured_limit_interpolated': interpolated_limit(results),
                          'points': len(results), 'out': out}))
    else:
        print(md)
        print(f'\n{len(results)} runs in {secs:.1f} s; table, figure and recordings in {out}')
    if stopped:
        raise KeyboardInterrupt
    failed = failure_summary(results)
    if failed:
        raise ToolError(failed)
    return 0


def cmd_ensemble(args):
    """Run every compensator on a Latin hypercube of perturbed plants; J1-J9 statistics."""
    base = run_config_from_args(args)
    loop = base.loop
    if not loop.excited or loop.model.reference is None:
        raise UsageError('an ensemble scores the RTHS criteria J1-J9: it needs --excite and a '
                         'plant with a reference (rths-benchmark)')
    texts = args.perturb or (BENCHMARK_PERTURBATIONS if loop.plant.name == 'rths-benchmark'
                             else [])
    try:
        perts = parse_perturbations(texts, loop)
        points = ensemble_points(perts, args.points, args.seed)
    except EnsembleError as e:
        raise UsageError(str(e)) from None
    given = args.compensators if args.compensators is not None else loop.compensator.spec
    comps = [c.strip() for c in given.split(';') if c.strip()]
    if not comps:
        raise UsageError(f'--compensators names no compensator, got {given!r} (give C1;C2;...)')
    try:
        comps = [loop.for_compensator(c).compensator.spec for c in comps]
    except ConfigError as e:
        raise UsageError(f'--compensators: {e}') from None
    twice = sorted({c for c in comps if comps.count(c) > 1})
    if twice:
        raise UsageError(f'--compensators names {twice[0]} twice (in canonical form)')
    try:                                           # every run built before any starts
        runs, keys = ensemble_runs(base, points, comps)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    _, runs_dir = campaign_out(args, ENSEMBLE_FILES, make=False)  # cheap refusals first
    paths = [ensemble_path(runs_dir, c, k) for c, k in keys]
    _check_existing(paths, args.force)
    caps = capacity(args, runs, [f'plant {k}, {c}' for c, k in keys])
    out, runs_dir = campaign_out(args, ENSEMBLE_FILES)
    try:
        for path in paths:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            check_output(path, args.force)
    except OSError as e:
        raise UsageError(f'--out: cannot make {runs_dir}: {e.strerror or e}') from None
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    scheduler = _scheduler(args.scheduler)
    stopped = None
    try:
        results, secs = run_points(runs, paths, jobs=args.jobs, progress=not args.json,
                                   force=args.force, stall_timeout=stall_timeout(args),
                                   scheduler=scheduler, fetch=not args.no_fetch,
                                   reuse=not args.fresh_processes, label='ensemble')
    except CampaignInterrupted as e:
        results, secs, stopped = list(e.results), e.seconds, e.why
    stats = ensemble_stats(results, keys, comps)
    md = ensemble_table(stats)
    if stopped:
        md += f'\n\nPARTIAL: stopped by {stopped}; the points that did not finish are left out'
    doc = {'stats': stats, 'points': points, 'seed': args.seed,
           'perturbations': [{'name': p.name, 'lo': p.lo, 'hi': p.hi} for p in perts],
           'compensators': comps, 'config': base.to_dict(), 'seconds': secs,
           'partial': bool(stopped), 'capacity': caps,
           'runs': [{'compensator': c, 'point': k,
                     'file': p if r is not None and os.path.lexists(p) else None,
                     'criteria': None if r is None else r.get('criteria'),
                     'verdict': None if r is None else r.get('verdict'),
                     'error': None if r is None else r.get('error')}
                    for (c, k), p, r in zip(keys, paths, results)]}
    try:
        write_text(os.path.join(out, 'ensemble.md'), md + '\n', args.force)
        write_text(os.path.join(out, 'ensemble.json'), json.dumps(doc), args.force)
    except OutputError as e:
        raise ToolError(str(e)) from None
    if args.json:
        print(json.dumps({'stats': stats, 'seconds': secs, 'out': out}))
    else:
        print(md)
        print(f'\n{len(runs)} runs ({len(points)} plants x {len(comps)} compensators) in '
              f'{secs:.1f} s; table, JSON and recordings in {out}')
    if stopped:
        raise KeyboardInterrupt
    failed = failure_summary([r for r in results if r is not None], 'the ensemble')
    if failed:
        raise ToolError(failed)
    return 0


def cmd_params(args):
    """Write a run's parameters file for nodes started on hosts of their own."""
    run = run_config_from_args(args)
    if run.hosts != 'local':
        raise UsageError('--hosts netns makes namespaces on this machine; for nodes on '
                         'machines of their own write the file with the default --hosts')
    check_recording_out(args.record, force=args.force, option='--record')
    if not args.out.endswith(('.yaml', '.yml')):
        raise UsageError(f'--out must name a .yaml file, got {args.out!r}')
    check_results([args.out], args.force)
    record = os.path.abspath(args.record)
    write_params(args.out, run, os.path.basename(record), record, force=args.force)
    print(f'parameters: {args.out} (the recorder writes {record})')
    print('on each host, with one ROS domain id N for all of them:')
    for role in ('recorder', 'guard' if run.guard else None, 'computer', 'plant'):
        if role:
            print(f'  scripts/start-node {role} --params {args.out} --domain N')
    print(f'then: scripts/hybrid analyze {record}')
    return 0


def register(sub):
    """Add ``run`` and ``sweep`` to the subparsers ``sub``."""
    p = sub.add_parser('run',
                       help='run the distributed loop (plant, computer, recorder processes)')
    add_loop_options(p)
    add_run_options(p)
    p.add_argument('--out', required=True, help='MCAP file to write, e.g. runs/case3.mcap')
    p.add_argument('--live', metavar='[HOST:]PORT', nargs='?', default=None,
                   const=f'{DEFAULT_HOST}:{DEFAULT_PORT}',
                   help='serve the run to Foxglove or Lichtblick as it is recorded (default '
                        f'{DEFAULT_HOST}:{DEFAULT_PORT}; another host exposes the run to that '
                        'network: anyone who reaches it can watch)')
    p.add_argument('--live-wait', type=float, default=None, metavar='S',
                   help='with --live: start the run once a viewer subscribes, or after S '
                        'seconds (default 0: at once)')
    p.add_argument('--live-viewers', type=int, default=None, metavar='N',
                   help=f'with --live: viewers served at once (default {MAX_VIEWERS}, '
                        f'{VIEWERS_RANGE[0]}..{VIEWERS_RANGE[1]}); one more is refused')
    _capacity_option(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser('sweep', help='distributed runs over a grid of samples per cycle')
    add_grid_options(p)
    add_run_options(p)
    p.add_argument('--out', default='out/sweep', help='output directory (default out/sweep)')
    add_campaign_options(p, 'points')
    _capacity_option(p)
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser('ensemble', help='every compensator on a Latin hypercube of perturbed '
                       'plants: the RTHS criteria J1-J9, their mean, spread and worst')
    add_loop_options(p)
    add_run_options(p)
    p.add_argument('--perturb', action='append', default=[], metavar='NAME=LO:HI',
                   help='a plant parameter and its range (repeatable; rths-benchmark: ke, '
                        "beta1, beta2, a3 at +-2 of the benchmark's standard deviations by "
                        'default)')
    p.add_argument('--points', type=int, default=8, help='plants in the hypercube (default 8)')
    p.add_argument('--seed', type=int, default=1, help="the hypercube's seed (default 1)")
    p.add_argument('--compensators', default=None, metavar='C1;C2;...',
                   help='the compensators to compare, separated by ; (default: --compensator)')
    p.add_argument('--out', default='out/ensemble', help='output directory (default '
                   'out/ensemble)')
    add_campaign_options(p, 'runs')
    _capacity_option(p)
    p.set_defaults(func=cmd_ensemble)
    p = sub.add_parser('params', help="write a run's parameters file for nodes started on hosts "
                       'of their own (scripts/start-node)')
    add_loop_options(p)
    add_run_options(p)
    p.add_argument('--out', required=True, help='the parameters file to write, e.g. run.yaml')
    p.add_argument('--record', required=True,
                   help="the MCAP file the recorder writes (a path on the recorder's host)")
    p.set_defaults(func=cmd_params)


def _capacity_option(p):
    p.add_argument('--capacity', choices=CAPACITY_MODES, default='check',
                   help=f'a wall run faster than {PROBE_BELOW * 1e3:g} ms per sample: measure '
                        "this machine's DDS round trip and CPU cost first and refuse a run it "
                        'cannot hold (check, default), only warn (warn), or measure nothing '
                        '(off)')


def _scheduler(text):
    """Check a ``--scheduler`` address (tcp://HOST:PORT); None without one."""
    return scheduler_address(text)
