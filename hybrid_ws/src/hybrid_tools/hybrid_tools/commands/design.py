"""Design commands: atlas (with ``--measured``, lockstep runs of the loop), advise, export."""

from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
import time

from compensators import ConfigError, RunConfig
from compensators.atlas import advise, atlas_grid, evaluate_point, point_loop, range_values
from compensators.compensator import standard_compensators
from compensators.export import export_loop, python_control_source
from hybrid_common.files import check_output, OutputError, write_text

from ..args import add_loop_options, check_out_dir, check_results, model_config_from_args
from ..errors import ToolError, UsageError
from ..meter import Meter

__all__ = ['register', 'evaluate_points', 'MAX_ATLAS_POINTS']

#: the result files of an atlas (its measured runs go to runs/ beside them)
ATLAS_FILES = ('atlas.json', 'atlas_limits.png', 'atlas_map.png')

#: most points an atlas or an advice may evaluate
MAX_ATLAS_POINTS = 20000
#: most points whose limit ``atlas --measured`` brackets (two runs each)
MAX_MEASURED_POINTS = 500


def _number_list(text, option, lo=None, hi=None, count_ok=True):
    """Read 'LO:HI:COUNT' or 'a,b,c' into a list of floats."""
    text = (text or '').strip()
    try:
        if ':' in text:
            if not count_ok:
                raise ValueError
            parts = text.split(':')
            if len(parts) != 3:
                raise ValueError
            a, b, c = float(parts[0]), float(parts[1]), int(parts[2])
            if c < 1 or c > 10000 or not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError
            vals = [a + (b - a) * i / (c - 1) for i in range(c)] if c > 1 else [a]
        else:
            vals = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        form = 'LO:HI:COUNT or a comma-separated list' if count_ok else 'a comma-separated list'
        raise UsageError(f'{option} takes {form} of numbers, got {text!r}') from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise UsageError(f'{option} needs finite numbers, got {text!r}')
    for v in vals:
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise UsageError(f'{option}: {v:g} is outside {lo:g} .. {hi:g}')
    return vals


def _compensators(args, loop):
    if not args.compensators:
        return standard_compensators(loop)
    sep = ';' if ';' in args.compensators else ' '
    return tuple(c.strip() for c in args.compensators.split(sep) if c.strip())


def _check_param(loop, name, option):
    names = loop.plant.parameter_names            # the pitch document's are ma, mq
    if name not in names:
        raise UsageError(f'{option}: {loop.plant.name} has no parameter {name!r} '
                         f'(parameters: {", ".join(names)})')


def _jobs(args):
    jobs = args.jobs or min(4, os.cpu_count() or 1)      # one process per core, at most 4
    if not 1 <= jobs <= 256:
        raise UsageError(f'--jobs must be 1..256, got {jobs}')
    return jobs


def _eval(task):
    loop, tolerance, (comp, param, value, tau) = task
    return evaluate_point(loop, param, value, tau, comp, tolerance=tolerance)


def evaluate_points(loop, grid, jobs=1, tolerance=0.10, progress=False):
    """
    Evaluate atlas points, spread over ``jobs`` processes (1: in this one).

    ``progress``: a bar on standard error when it is a terminal.
    """
    tasks = [(loop, tolerance, g) for g in grid]
    meter = Meter('points', len(tasks), enabled=progress)
    out = []
    try:
        if jobs <= 1 or len(tasks) < 2:
            for t in tasks:
                out.append(_eval(t))
                meter.step()
            return out
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            for r in ex.map(_eval, tasks, chunksize=max(1, len(tasks) // (8 * jobs))):
                out.append(r)
                meter.step()
        return out
    finally:
        meter.close()


def _grid_or_fail(loop, param, values, taus, comps):
    grid = atlas_grid(loop, param, values, taus, comps)
    if len(grid) > MAX_ATLAS_POINTS:
        raise UsageError(f'{len(grid)} atlas points is more than {MAX_ATLAS_POINTS}; use fewer '
                         'values, delays or compensators')
    for comp in comps:
        try:
            loop.for_compensator(comp)
        except Exception as e:              # ConfigError: a name the plant does not take
            raise UsageError(f'--compensators: {comp}: {e}') from None
    return grid


def cmd_atlas(args):
    """Stability limit and accuracy bound over a parameter x tau/T x compensator grid."""
    loop = model_config_from_args(args, 'atlas', need_rate=False)
    _check_param(loop, args.param, '--param')
    values = _number_list(args.values, '--values')
    taus = _number_list(args.taus, '--taus', 0.0, 50.0)
    comps = _compensators(args, loop)
    grid = _grid_or_fail(loop, args.param, values, taus, comps)
    measured = _measured_options(args, loop) if args.measured else None
    jobs = _jobs(args)
    check_out_dir(args.out, '--out')         # every option is checked before --out is made
    check_results([os.path.join(args.out, name) for name in ATLAS_FILES], args.force)
    t0 = time.perf_counter()
    pts = evaluate_points(loop, grid, jobs, progress=not args.json)
    secs = time.perf_counter() - t0
    table = {'config': loop.to_dict(), 'param': args.param, 'values': values, 'taus': taus,
             'compensators': list(comps), 'seconds': secs,
             'points': [p.to_dict() for p in pts]}
    failed = 0
    if measured is not None:
        rows, failed = _measure(args, loop, pts, measured)
        for d, m in zip(table['points'], rows):
            d['measured'] = m
        table['measured'] = measured
    from ..figures import atlas_figures
    try:
        os.makedirs(args.out, exist_ok=True)
        path = os.path.join(args.out, 'atlas.json')
        write_text(path, json.dumps(table, indent=1), args.force)
        figs = atlas_figures(loop, table, args.out)
    except OutputError as e:
        raise ToolError(str(e)) from None
    except OSError as e:
        raise ToolError(f'cannot write the atlas to {args.out}: {e.strerror or e}') from None
    if args.json:
        print(json.dumps(dict(table, figures=figs)))
        return 0
    print(f'atlas of {loop.plant_text} over {args.param} = {values[0]:g} .. {values[-1]:g} '
          f'({len(values)} values), tau/T {", ".join(f"{v:g}" for v in taus)}: {len(pts)} '
          f'points in {secs:.2f} s')
    print(f'{"compensator":<26} {"tau/T":>6} {"worst limit":>12} {"worst bound":>12}')
    for comp in comps:
        for tau in ((0.0,) if comp == 'ideal' else taus):
            mine = [p for p in pts if p.compensator == comp and p.tau_over_t == tau]
            print(f'{comp:<26} {tau:6g} {_worst(mine, "stable_from"):>12} '
                  f'{_worst(mine, "accurate_from"):>12}')
    if any(p.error for p in pts):
        first = next(p for p in pts if p.error)
        print(f'* {sum(1 for p in pts if p.error)} point(s) have no loop, e.g. '
              f'{args.param} = {first.value:g}: {first.error}')
    if measured is not None:
        rows = [(p, d['measured']) for p, d in zip(pts, table['points']) if d['measured']]
        agree = sum(1 for _, m in rows if m['agrees'])
        off = [(p, m) for p, m in rows if m['agrees'] is False]
        print(f'measured ({2 * len(rows)} lockstep runs at {1 - measured["margin"]:g} and '
              f'{1 + measured["margin"]:g} x each limit, {measured["seconds"]:.1f} s): '
              f'{agree} of {len(rows)} limits confirmed (unstable below, stable above), '
              f'{len(off)} not, {failed} run(s) failed')
        for p, m in off:
            print(f'  NOT CONFIRMED: {p.compensator}, {args.param} = {p.value:g}, tau/T '
                  f'{p.tau_over_t:g}: limit {p.limit:.2f}; measured '
                  f'{"stable" if m["below"]["stable"] else "unstable"} at '
                  f'{m["below"]["n"]:.2f}, {"stable" if m["above"]["stable"] else "unstable"} '
                  f'at {m["above"]["n"]:.2f}')
    print(f'table {path}; figures {", ".join(figs)}')
    if failed:
        from ..campaign import BRACKET, failure_summary
        runs = [d['measured'][side] for d in table['points'] if d.get('measured')
                for side, _ in BRACKET]
        raise ToolError(f'{failure_summary(runs, "the atlas")} (see {path})')
    return 0


def _measured_options(args, loop):
    """Check the ``--measured`` options before anything runs; returns their record."""
    if not 0.01 <= args.margin <= 0.5:
        raise UsageError(f'--margin must be 0.01..0.5, got {args.margin:g}')
    try:
        RunConfig(loop=loop, clock='lockstep', cycles=args.cycles, fine_steps=args.fine_steps)
    except ConfigError as e:
        raise UsageError(f'--measured: {e}') from None
    from .runs import _scheduler
    return {'margin': args.margin, 'cycles': args.cycles, 'fine_steps': args.fine_steps,
            'scheduler': _scheduler(args.scheduler), 'runs': os.path.join(args.out, 'runs')}


def _measure(args, loop, pts, measured):
    """Run the brackets of every point with a limit; returns (rows, failed runs)."""
    from ..campaign import BRACKET, bracket_path, bracketed, measure_atlas
    todo = bracketed(pts)
    if len(todo) > MAX_MEASURED_POINTS:
        raise UsageError(f'--measured: {len(todo)} limits to bracket is more than '
                         f'{MAX_MEASURED_POINTS}; use fewer values, delays or compensators')
    runs_dir = measured['runs']
    check_out_dir(runs_dir, '--out')
    try:
        for k in todo:
            for side, _ in BRACKET:
                check_output(bracket_path(runs_dir, k, side), args.force)
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    rows, secs = measure_atlas(loop, pts, runs_dir, args.margin, args.cycles, args.fine_steps,
                               progress=not args.json, force=args.force,
                               scheduler=measured['scheduler'],
                               reuse=not args.fresh_processes)
    measured['seconds'] = secs
    failed = sum(1 for m in rows if m for side, _ in BRACKET if m[side]['error'])
    return rows, failed


def _worst(points, what):
    """Return the largest rate any point with a loop needs (never, -; *: some have none)."""
    vals = [getattr(p, what)() for p in points if not p.error]
    mark = '*' if len(vals) < len(points) else ''
    if not vals:
        return '-' + mark
    v = max(vals)
    return ('never' if not math.isfinite(v) else f'{v:.2f}') + mark


def cmd_advise(args):
    """Which compensator and how many samples per cycle keep the loop right over a range."""
    name, sep, rng = (args.range or '').partition('=')
    if not sep:
        raise UsageError(f'--range takes NAME=LO:HI, got {args.range!r}')
    if args.plant in (None, 'pitch') and args.mq is None:
        args.mq = -1.0                        # the reference loop; the range sets M_Q
    loop = model_config_from_args(args, 'advise', need_rate=False)
    _check_param(loop, name.strip(), '--range')
    lo_hi = rng.split(':')
    try:
        low, high = float(lo_hi[0]), float(lo_hi[1])
        if len(lo_hi) != 2 or not (math.isfinite(low) and math.isfinite(high)) or low == high:
            raise ValueError
    except (ValueError, IndexError):
        raise UsageError(f'--range takes NAME=LO:HI with two different numbers, got '
                         f'{args.range!r}') from None
    low, high = min(low, high), max(low, high)
    for end in (low, high):           # a range the plant refuses at an end: say so now
        try:
            point_loop(loop, name.strip(), end, loop.tau_over_t, loop.compensator.spec)
        except ConfigError as e:
            raise UsageError(f'--range {args.range}: at {name.strip()} = {end:g} there is no '
                             f'loop ({" ".join(str(e).split())})') from None
    taus = (_number_list(args.tau_list, '--tau-over-t', 0.0, 50.0, count_ok=False)
            if args.tau_list else [loop.tau_over_t])
    if not 2 <= args.points <= 1000:
        raise UsageError(f'--points must be 2..1000, got {args.points}')
    comps = _compensators(args, loop)
    values = range_values(low, high, args.points)
    grid = _grid_or_fail(loop, name.strip(), values, taus, comps)
    t0 = time.perf_counter()
    pts = evaluate_points(loop, grid, _jobs(args), progress=not args.json)
    adv = advise(loop, name.strip(), low, high, taus, pts, comps, n_values=args.points)
    secs = time.perf_counter() - t0
    if args.json:
        print(json.dumps(dict(adv.to_dict(), seconds=secs)))
        return 0
    print(f'{loop.plant_text}: {name.strip()} from {low:g} to {high:g} ({args.points} values), '
          f'tau/T {", ".join(f"{v:g}" for v in taus)}; samples per cycle of wn = '
          f'{adv.reference_wn:.4g} rad/s')
    print(f'{"compensator":<26} {"stable from":>12} {"accurate from":>14}   worst point')
    for c in adv.compensators:
        if c.unusable:
            print(f'{c.name:<26} {"-":>12} {"-":>14}   cannot run it: {c.unusable}')
            continue
        w = c.worst
        print(f'{c.name:<26} {_n(c.stable_from):>12} {_n(c.accurate_from):>14}   '
              f'{name.strip()} = {w["value"]:g}, tau/T = {w["tau_over_t"]:g}')
    r = adv.recommended
    if r is None:
        print('no compensator keeps the loop stable over the whole range at any rate up to '
              '1000 samples/cycle')
    else:
        what = 'stable and within 10 %' if r['accurate'] else 'stable (none is accurate ' \
            'everywhere)'
        print(f'recommended: {r["name"]} at {math.ceil(r["samples_per_cycle"] * 10) / 10:g} '
              f'samples per cycle or more (T <= {r["period"]:.4g} s): {what} over the whole '
              f'range; hardest at {name.strip()} = {r["worst"]["value"]:g}')
    print(f'({len(pts)} points in {secs:.2f} s)')
    return 0


def _n(v):
    return 'never' if v is None else f'{v:.2f}'


def cmd_export(args):
    """Write the sampled closed loop as discrete state space (python-control or JSON)."""
    loop = model_config_from_args(args, 'export')
    data = export_loop(loop)
    text = (python_control_source(data) if args.format == 'python-control'
            else json.dumps(data, indent=1) + '\n')
    if args.out in (None, '-'):
        print(text, end='')
        return 0
    check_results([args.out], args.force)
    try:
        write_text(args.out, text, args.force)
    except OutputError as e:
        raise ToolError(str(e)) from None
    print(args.out)
    return 0


def register(sub):
    """Add the design commands to the subparsers ``sub``."""
    s = sub.add_parser('atlas', help='stability limit and accuracy bound over a plant parameter '
                       'x tau/T x compensator grid (JSON table and figures)')
    add_loop_options(s)
    s.add_argument('--param', default=None, help='the plant parameter to vary (pitch: mq or '
                   'ma; default mq for pitch, else required)')
    s.add_argument('--values', required=True,
                   help='LO:HI:COUNT or a comma-separated list (negative values after =, '
                        'e.g. --values=-2:-0.2:10)')
    s.add_argument('--taus', default='1', help='tau/T values, comma-separated (default 1)')
    s.add_argument('--compensators', default=None,
                   help="names separated by spaces or ';' (default: every standard one the "
                        'plant takes)')
    s.add_argument('--jobs', type=int, default=None,
                   help='worker processes (default: one per core, at most 4)')
    s.add_argument('--out', required=True, help='output directory')
    g = s.add_argument_group('measured column (lockstep runs of the distributed loop)')
    g.add_argument('--measured', action='store_true',
                   help='bracket every limit with two runs, at (1 - margin) and (1 + margin) '
                        'times it: unstable below and stable above confirms it')
    g.add_argument('--margin', type=float, default=0.1, help='relative bracket (default 0.1)')
    g.add_argument('--cycles', type=float, default=12.0,
                   help="length of each run in cycles of the point's natural frequency "
                        '(default 12)')
    g.add_argument('--fine-steps', type=int, default=50,
                   help='plant states per sample (default 50)')
    g.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                   help='run them on a Dask cluster (as hybrid sweep --scheduler)')
    g.add_argument('--fresh-processes', action='store_true',
                   help='new loop processes for every run (default: reused)')
    g.add_argument('--force', action='store_true',
                   help="replace the atlas's files in OUT (and recordings in OUT/runs)")
    s.set_defaults(func=_atlas_entry)
    s = sub.add_parser('advise', help='the compensator and the samples per cycle that keep the '
                       'loop stable and accurate over a parameter range')
    add_loop_options(s)
    s.add_argument('--range', required=True, metavar='NAME=LO:HI',
                   help='the plant parameter and its range, e.g. mq=-2:-0.2')
    s.add_argument('--taus', dest='tau_list', default=None, metavar='LIST',
                   help='several tau/T the loop meets, comma-separated (default --tau-over-t)')
    s.add_argument('--points', type=int, default=13,
                   help='parameter values evaluated across the range (default 13)')
    s.add_argument('--compensators', default=None,
                   help="names separated by spaces or ';' (default: every standard one)")
    s.add_argument('--jobs', type=int, default=None,
                   help='worker processes (default: one per core, at most 4)')
    s.set_defaults(func=cmd_advise)
    s = sub.add_parser('export', help='the sampled closed loop as discrete state space '
                       '(python-control source or JSON)')
    add_loop_options(s)
    s.add_argument('--format', choices=('python-control', 'json'), default='python-control')
    s.add_argument('--out', default=None, help='output file (default: standard output)')
    s.add_argument('--force', action='store_true', help='replace an existing --out')
    s.set_defaults(func=cmd_export)


def _atlas_entry(args):
    if args.param is None:
        if args.plant not in (None, 'pitch'):
            raise UsageError('--param is required for a plant other than pitch')
        args.param = 'mq'
    if args.mq is None and (args.plant in (None, 'pitch')):
        args.mq = -1.0
    return cmd_atlas(args)
