"""Scenario commands: ``scenario NAME`` (a set of runs told as one story, with one figure)."""

import json
import os
import sys

from compensators import ConfigError
from compensators.params import CLOCKS
from hybrid_common.files import check_output, OutputError

from ..args import check_out_dir, number, stall_timeout
from ..errors import UsageError
from ..scenario import rths_table, run_scenario, scenario_paths, SCENARIOS

__all__ = ['register']


def _fmt(v, spec='.4g', none='-'):
    return none if v is None else format(v, spec)


def print_drift(summary):
    """Print the numbers of a moving-delay scenario: one row per run."""
    print(f'{summary["scenario"]}: {summary["text"]}\nschedule: {summary["schedule"]}')
    if summary.get('excitation'):
        print(f'excitation: {summary["excitation"]}')
    head = (f'{"run":34} {"designs":>7} {"max |z|":>8} {"unstable":>9} {"ALARM":>8} '
            f'{"est.err":>8} {"free from":>9} {"free |z|":>9} {"model":>8} {"growth":>8} '
            f'{"vs ref":>8}')
    print('\n' + head + '\n' + '-' * len(head))
    for r in summary['runs']:
        f = r.get('free') or {}
        print(f'{r["label"]:34} {r["designs"]:7d} {_fmt(r["radius_max"], ".4f"):>8} '
              f'{_fmt(r["first_unstable_t"], ".2f"):>9} {_fmt(r["first_alarm_t"], ".2f"):>8} '
              f'{_fmt(r["estimate_error_max_over_t"], ".4f"):>8} '
              f'{_fmt(f.get("t0"), ".2f"):>9} '
              f'{_fmt(f.get("radius"), ".5f"):>9} {_fmt(f.get("model_radius"), ".5f"):>8} '
              f'{_fmt(f.get("growth"), ".3g"):>8} '
              f'{_fmt(r.get("reference_max_relative"), ".1e"):>8}')
    print('\nmax |z|: the design in use at the realised delay (exact model); unstable, ALARM: '
          'first time (s) the model says |z| >= 1 and the guard raised ALARM; est.err: the '
          "delay estimate's largest error in T; free |z|: identified from the recorded samples "
          'from "free from" (s) on, where the loop runs free at its last design (after the '
          'excitation, the ramp and the last re-design), beside the exact model of that design '
          '(model); growth: the largest |alpha| of the last natural period over that of the '
          'first there; vs ref: largest relative difference from the reference simulation')
    why = [(r['label'], r['free']['why']) for r in summary['runs']
           if (r.get('free') or {}).get('why')]
    for label, text in why:
        print(f'{label}: not identified ({text})')
    print(f'\nfigure: {summary["figure"]}\nnumbers: {summary["json"]}')


def print_scenario(summary):
    """Print a scenario's numbers, one run per paragraph."""
    if summary.get('kind') == 'drift':
        print_drift(summary)
        return
    if summary.get('kind') == 'rths':
        print(f'{summary["scenario"]}: {summary["text"]}\n')
        print(rths_table(summary))
        worst = max((r.get('reference_max_relative') or 0.0) for r in summary['runs'])
        print(f'\nevery lockstep run against its reference simulation: largest relative '
              f'difference {worst:.2e}')
        print(f'\nfigure: {summary["figure"]}\nnumbers: {summary["json"]}')
        return
    print(f'{summary["scenario"]}: {summary["text"]}')
    for r in summary['runs']:
        print(f'\n{r["label"]}: outcome {r["outcome"]}, verdict {r["verdict"]}'
              f' ({r["wall_seconds"]:.1f} s wall)')
        if r['overload_t'] is not None:
            print(f'  overload at t = {r["overload_t"]:.4f} s ({r["overload_cycles"]:.2f} '
                  'cycles)')
        if r['policy']:
            print(f'  first WARN  t = {_fmt(r["first_warn_t"], ".4f")} s (M_Q = '
                  f'{_fmt(r["mq_at_warn"])}), lead before overload '
                  f'{_fmt(r["warn_lead_cycles"], ".2f")} cycles')
            print(f'  first ALARM t = {_fmt(r["first_alarm_t"], ".4f")} s (M_Q = '
                  f'{_fmt(r["mq_at_alarm"])}), lead before overload '
                  f'{_fmt(r["alarm_lead_cycles"], ".2f")} cycles')
        if r['fallback_to']:
            print(f'  fallback to {r["fallback_to"]} from t = {r["fallback_t"]:.4f} s '
                  f'(M_Q = {r["mq_at_fallback"]:.4g})')
        e = r['error']
        if e and r['overload_t'] is None:
            print(f'  error vs the ideal solution: alpha RMS {e["rms_alpha"]:.4g}, max '
                  f'{e["max_alpha"]:.4g}')
        if 'reference_max_relative' in r:
            print(f'  against the reference simulation (same policy): largest relative '
                  f'difference {r["reference_max_relative"]:.2e}')
    print(f'\nfigure: {summary["figure"]}\nnumbers: {summary["json"]}')


def cmd_scenario(args):
    """Run a named scenario: its runs, the analysis, one figure and the numbers."""
    out = args.out
    if args.clock == 'lockstep' and args.time_scale != 1.0:
        raise UsageError('--time-scale applies to --clock wall only')
    try:
        SCENARIOS[args.name].runs(args.clock, args.time_scale)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    stall_timeout(args)                          # every check before the folder is made
    check_out_dir(out, '--out')
    recs, png, js = scenario_paths(args.name, out)
    try:
        for path in recs + [png, js]:
            check_output(path, args.force)
    except OutputError as e:
        raise UsageError(f'--out: {e}') from None
    progress = None if args.json else (lambda m: print(m, file=sys.stderr, flush=True))
    summary = run_scenario(args.name, out, clock=args.clock, time_scale=args.time_scale,
                           force=args.force, progress=progress,
                           stall_timeout=stall_timeout(args))
    if args.json:
        print(json.dumps(summary))
    else:
        print_scenario(summary)
    return 0


def register(sub):
    """Add ``scenario`` to the subparsers ``sub``."""
    names = ', '.join(f'{k} ({v.text})' for k, v in SCENARIOS.items())
    p = sub.add_parser('scenario', help='a named set of distributed runs with one figure: '
                       + names)
    p.add_argument('name', choices=sorted(SCENARIOS), help='the scenario')
    p.add_argument('--out', default=os.path.join('out', 'scenario'),
                   help='output directory (default out/scenario)')
    p.add_argument('--clock', choices=CLOCKS, default='lockstep',
                   help='lockstep (default: deterministic, checked against the reference '
                        'simulation) or wall')
    p.add_argument('--time-scale', type=number('--time-scale'), default=1.0,
                   help='problem seconds per wall second (wall clock)')
    p.add_argument('--stall-timeout', type=number('--stall-timeout'), default=None,
                   help='wall seconds a process may go without progress')
    p.add_argument('--force', action='store_true', help='replace existing outputs')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_scenario)
