"""``hybrid analyze``, ``replay`` and ``sweep``."""

import json
import math
import os

from .errors import ToolError, UsageError
from .paths import check_out_dir, check_png

__all__ = ['register']


def cmd_analyze(args):
    from .analysis import analyze, plot
    from .recording import read_recording
    if args.plot:
        check_png(args.plot, '--plot')
    rec = read_recording(args.file)
    res = analyze(rec)
    code = 0 if res['verdict'] in ('stable', 'UNSTABLE') else 1
    if args.plot:
        try:
            plot(rec, res, args.plot)
        except OSError as e:
            raise ToolError(f'cannot write {args.plot}: {e.strerror or e}') from None
    if args.json:
        print(json.dumps(res))
        return code
    cfg = rec.config
    lp = cfg.loop
    print(f'{args.file}: {lp.compensator.spec}, M_Q={lp.mq:g} M_alpha={lp.ma:g}, '
          f'{lp.samples_per_cycle:.4g} samples/cycle, tau/T={lp.tau_over_t:g}, clock {cfg.clock}')
    if rec.truncated:
        print(f'TRUNCATED recording: analysed the {rec.messages_used} messages recovered')
    for p in rec.problems:
        print(f'file: {p}')
    tm = res['timing']
    for name in ('period', 'delay'):
        s = tm[name]
        if s:
            nom = tm[f'nominal_{name}']
            print(f'realised {name}: mean {s["mean"]:.6g} s (nominal {nom:.6g}), p50 {s["p50"]:.6g}, '
                  f'p99 {s["p99"]:.6g}, max {s["max"]:.6g}')
    print(f'messages lost {tm["lost"]}, reordered {tm["reordered"]}, overruns {tm.get("overruns", 0)}, '
          f'missed {tm.get("missed", 0)}, stale {tm.get("stale", 0)}')
    st = res['stretch']
    where = ('' if st['whole'] else
             f', the longest clean stretch j = {st["first_j"]}..{st["last_j"]} of '
             f'{res["samples_recorded"]} recorded')
    print(f'identified roots (order {res["identified"]["order"]}, from {res["samples"]} samples'
          f'{where}):')
    for r in res['identified']['roots']:
        print(f'  s = {r["s"][0]:+.6f} {r["s"][1]:+.6f}j   |z| = {r["abs_z"]:.6f}   '
              f'{r["frequency"]:.4f} rad/s   damping {r["damping"] if r["damping"] is None else round(r["damping"], 4)}')
    print('analytic roots:')
    for r in res['analytic']['roots']:
        print(f'  s = {r["s"][0]:+.6f} {r["s"][1]:+.6f}j   |z| = {r["abs_z"]:.6f}   '
              f'{"principal" if r["principal"] else "extra"}')
    if res.get('dominant'):
        print(f'dominant root: identified vs analytic relative distance {res["dominant"]["relative"]:.2e}')
    e = res['error']
    if e:
        print(f'error vs ideal continuous solution: alpha RMS {e["rms_alpha"]:.4g} max {e["max_alpha"]:.4g}; '
              f'Q RMS {e["rms_Q"]:.4g} max {e["max_Q"]:.4g}')
    if res.get('realised_model_error'):
        print(res['realised_model_error'])
    for m in res['mismatch']:
        print(f'MISMATCH: {m}')
    for r in res['incomplete']:
        print(f'INCOMPLETE: {r}')
    ident = 'stable' if res['stable'] else 'UNSTABLE'
    if res['verdict'] in ('stable', 'UNSTABLE'):
        print(f'verdict: {res["verdict"]}' + (' (overload)' if res['overload'] else ''))
    else:
        print(f'verdict: {res["verdict"]} (the identified stretch alone looks {ident}'
              f'{", overload" if res["overload"] else ""}; not a verdict on the whole run)')
    return code


def cmd_sweep(args):
    from .cli import loop_config_from_args
    from .cli_run import run_config_from_args
    from .sweep import interpolated_limit, parse_grid, run_sweep, sweep_figure, sweep_table
    try:
        grid = parse_grid(args.grid)
    except ValueError as e:
        raise UsageError(f'--samples-per-cycle: {e}') from None
    args.samples_per_cycle, args.period = grid[0], None
    base = run_config_from_args(args)
    loop_config_from_args(args)
    if args.jobs is not None and not 1 <= args.jobs <= 16:
        raise UsageError(f'--jobs must be 1..16, got {args.jobs}')
    out = args.out
    from hybrid_common.files import OutputError, check_output
    from .sweep import point_path
    runs_dir = os.path.join(out, 'runs')
    check_out_dir(runs_dir, '--out')
    try:
        for n in grid:
            check_output(point_path(runs_dir, n), args.force)
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    from .cli_run import stall_timeout
    results, secs = run_sweep(base, grid, runs_dir, jobs=args.jobs, progress=not args.json,
                              force=args.force, stall_timeout=stall_timeout(args))
    md, meas, al = sweep_table(base, results)
    with open(os.path.join(out, 'sweep.md'), 'w') as fh:
        fh.write(md + '\n')
    with open(os.path.join(out, 'sweep.json'), 'w') as fh:
        json.dump({'results': results, 'measured_limit': meas, 'analytic_limit': al,
                   'measured_limit_interpolated': interpolated_limit(results),
                   'seconds': secs, 'config': base.to_dict()}, fh)
    sweep_figure(base, results, os.path.join(out, 'sweep.png'))
    if args.json:
        print(json.dumps({'measured_limit': meas, 'analytic_limit': al, 'seconds': secs,
                          'measured_limit_interpolated': interpolated_limit(results),
                          'points': len(results), 'out': out}))
    else:
        print(md)
        print(f'\n{len(results)} runs in {secs:.1f} s; table, figure and recordings in {out}')
    if any(r.get('error') for r in results):
        raise ToolError(f'{sum(1 for r in results if r.get("error"))} run(s) of the sweep failed')
    return 0


def cmd_replay(args):
    from .replay import replay
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f'--rate must be > 0, got {args.rate!r}')
    if not (math.isfinite(args.wait) and args.wait >= 0):
        raise UsageError(f'--wait must be >= 0, got {args.wait!r}')
    if args.domain is not None and not 0 <= args.domain <= 232:
        raise UsageError(f'--domain must be a ROS domain id 0..232, got {args.domain}')
    n = replay(args.file, rate=args.rate, domain=args.domain, wait_subscribers=args.wait)
    print(f'replayed {n} messages from {args.file}')
    return 0


def register(sub, add_loop_options, add_run_options):
    p = sub.add_parser('analyze', help='root and error analysis of a recording (no ROS needed)')
    p.add_argument('file', help='RUN.mcap')
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', help='write time histories and the s-plane to this PNG')
    p.set_defaults(func=cmd_analyze)
    p = sub.add_parser('sweep', help='distributed runs over a grid of samples per cycle')
    add_loop_options(p)
    add_run_options(p)
    # the grid replaces the single rate of the loop options
    for a in p._actions:
        if a.dest == 'samples_per_cycle':
            a.type = str
            a.dest = 'grid'
            a.required = True
            a.help = 'grid START:STOP[:STEP] or a list, e.g. 8:30:1'
    p.add_argument('--out', default='out/sweep', help='output directory (default out/sweep)')
    p.add_argument('--jobs', type=int, default=None, help='runs at once (default: cores)')
    p.set_defaults(func=cmd_sweep, period=None)
    p = sub.add_parser('replay', help='republish a recording onto ROS (with /clock)')
    p.add_argument('file')
    p.add_argument('--rate', type=float, default=1.0, help='speed factor against the recording (default 1)')
    p.add_argument('--domain', type=int, default=None, help='ROS domain (default: ROS_DOMAIN_ID)')
    p.add_argument('--wait', type=float, default=2.0,
                   help='seconds to wait for a subscriber before the first message (default 2)')
    p.set_defaults(func=cmd_replay)
