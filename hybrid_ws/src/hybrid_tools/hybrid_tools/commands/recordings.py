"""Recording commands: ``analyze`` (no ROS) and ``replay`` (onto ROS)."""

import json
import math
import os
import sys

from hybrid_common.exits import EXIT_FAILED
from hybrid_common.files import OutputError
from hybrid_common.live import (check_viewers, DEFAULT_HOST, DEFAULT_PORT, format_address,
                                LiveError, MAX_VIEWERS, REPLAY_MAX_WAIT, servable,
                                VIEWERS_RANGE)
from hybrid_common.topics import DOMAIN_RANGE
import numpy as np

from ..analysis import analyze, is_verdict, timing_counts
from ..args import check_png
from ..errors import UsageError
from ..figures import run_figure
from ..meter import status
from ..recording import read_recording
from ..replay import RATE_RANGE, replay, serve_recording

__all__ = ['register']


def cmd_analyze(args):
    """
    Print (or give as JSON) the root and error analysis of a recording; then its figure.

    The text comes first, so a figure that cannot be drawn or written never takes it along:
    that is one line on stderr and exit status 1 after it.
    """
    if args.plot:
        check_png(args.plot, '--plot', args.force)
    status(f'analyze: reading {args.file}')
    rec = read_recording(args.file)
    status(f'analyze: {rec.output["j"].size} samples: timing, roots, the model and the error')
    res = analyze(rec)
    code = _print_analysis(args, rec, res)
    if args.plot:
        try:
            status(f'analyze: drawing {args.plot}')
            run_figure(rec, res, args.plot)
        except Exception as e:      # noqa: B902 (whatever it is, the text is out already)
            if os.environ.get('HYBRID_DEBUG'):
                raise
            sys.stdout.flush()
            print(f'hybrid: error: --plot {args.plot}: {_figure_failure(e)}', file=sys.stderr)
            return EXIT_FAILED
    return code


def _figure_failure(e):
    """Say in one line why a figure was not made."""
    if isinstance(e, OutputError):
        text = str(e)
    elif isinstance(e, OSError):
        text = f'cannot write it: {e.strerror or e}'
    else:
        text = f'the figure could not be drawn ({type(e).__name__}: {e})'
    return ' '.join(text.split())[:300]


def _print_analysis(args, rec, res):
    """Print the analysis (text or JSON); return the exit status its verdict gives."""
    code = 0 if is_verdict(res['verdict']) else EXIT_FAILED
    if args.json:
        print(json.dumps(res))
        return code
    cfg = rec.config
    lp = cfg.loop
    moving = lp.schedule is not None and 'tau' in lp.schedule.names
    tau = (f'tau/T following {lp.schedule.text()}' if moving else f'tau/T={lp.tau_over_t:g}')
    print(f'{args.file}: {lp.compensator.spec}, {lp.plant_text}, '
          f'{lp.samples_per_cycle:.4g} samples/cycle, {tau}, clock {cfg.clock}')
    if rec.truncated:
        print(f'TRUNCATED recording: analysed the {rec.messages_used} messages recovered')
    for p in rec.problems:
        print(f'file: {p}')
    tm = res['timing']
    for name in ('period', 'delay'):
        s = tm[name]
        if s:
            nom = f'nominal {tm[f"nominal_{name}"]:.6g}'
            beyond = tm.get('delay_beyond_scheduled')
            if name == 'delay' and moving and beyond:
                nom = f'scheduled: {beyond["mean"]:+.3g} s beyond it on average'
            print(f'realised {name}: mean {s["mean"]:.6g} s ({nom}), '
                  f'p50 {s["p50"]:.6g}, '
                  f'p99 {s["p99"]:.6g}, max {s["max"]:.6g}')
    print(timing_counts(tm))
    st = res['stretch']
    where = ('' if st['whole'] else
             f', the longest clean stretch j = {st["first_j"]}..{st["last_j"]} of '
             f'{res["samples_recorded"]} recorded')
    ex = res.get('excitation')
    if ex:
        share = (f', forced share {ex["forced_share"]:.3g}' if 'forced_share' in ex else '')
        src = ex['identified_from']
        how = (f'no roots identified ({src[len("nothing: "):]})' if src.startswith('nothing')
               else f'roots identified from the {src.split(" (")[0]}{share}')
        print(f'excitation: {ex["spec"]} ({ex["name"]}, {ex["unit"] or "no unit"}); {how}')
    if res.get('rig'):
        print(f'rig: {res["rig"]["spec"]} ({res["rig"]["note"]})')
    idf = res['identified']
    used = (ex or {}).get('free_samples', res['samples'])
    if idf['order']:
        print(f'identified roots (order {idf["order"]}, from {used} samples{where}):')
    else:
        print(f'identified roots: none, from {used} samples{where} '
              f'({_why_none(res)})')
    for r in idf['roots']:
        zeta = '-' if r['zeta'] is None else f'{r["zeta"]:.4f}'
        print(f'  s = {_s_text(r["s"])}   |z| = {r["abs_z"]:.6f}   '
              f'wn {r["wn"]:.5f} rad/s   zeta {zeta}')
    design = res['analytic']['design']
    print('analytic roots' + _design_text(design) + ':')
    for r, principal in zip(res['analytic']['roots'], _principal(res['analytic']['roots'], lp)):
        print(f'  s = {_s_text(r["s"])}   |z| = {r["abs_z"]:.6f}   '
              f'{"principal" if principal else "extra"}')
    if res.get('dominant'):
        print('dominant root: identified vs analytic relative distance '
              f'{res["dominant"]["relative"]:.2e}')
    e = res['error']
    if e:
        names = lp.model.states[::-1] if lp.is_pitch else lp.model.states
        print('error vs ideal continuous solution: ' + '; '.join(
            f'{k} RMS {e["rms_" + k]:.4g} max {e["max_" + k]:.4g}' for k in names))
    cr = res.get('criteria')
    if cr and 'error' in cr:
        print(f'RTHS criteria: not computed ({cr["error"]})')
    elif cr:
        print('RTHS criteria (J1 ms, J2-J9 %): ' + '  '.join(
            f'{k} {cr[k]:.3g}' for k in ('J1', 'J2', 'J3', 'J4', 'J5', 'J6', 'J7', 'J8', 'J9')
            if cr[k] is not None))
    if res.get('realised_model_error'):
        print(res['realised_model_error'])
    dm = res.get('delay_margin')
    if dm and (dm['nominal_stable'] or dm['design']['which'] != 'configured'):
        print(f'delay margin{_design_text(dm["design"])}: {_margin_text(dm)}; realised extra '
              f'delay {dm["realised_extra_s"]:.4g} s'
              + ('  DELAY MARGIN EXCEEDED' if dm['exceeded'] else ''))
    first = res.get('initial')
    if first:
        print(f'initial design{_design_text(first["design"], False)}: largest |z| '
              f'{first["analytic"]["spectral_radius"]:.6f}, delay margin '
              f'{_margin_text(first["delay_margin"])}')
    for m in res['mismatch']:
        print(f'MISMATCH: {m}')
    for r in res['incomplete']:
        print(f'INCOMPLETE: {r}')
    gd = res.get('guard')
    if gd:
        def when(key):
            t = gd[f'first_{key}_t']
            return 'never' if t is None else f'{t:.6g} s{_mq_text(gd[f"mq_at_{key}"])}'
        print(f'guard ({gd["policy"]}): {gd["verdicts"]} verdicts, ' + ', '.join(
            f'{k} {v}' for k, v in gd['levels'].items()) + f'; first WARN {when("warn")}, '
            f'first ALARM {when("alarm")}'
            + ('' if gd['stop_t'] is None else f'; the run stopped at {gd["stop_t"]:.6g} s'))
    for sw in res.get('switches') or []:
        print(f'switch: {sw["from"]} -> {sw["to"]} from sample {sw["j"]}, t = {sw["t"]:.6g} s'
              f'{_mq_text(sw["mq"])}')
    ad = res.get('adapt')
    if ad:
        err = ad['estimate_error_max_over_t']
        unstable = ad['first_unstable_t']
        print(f'adapt {ad["mode"]} (window {ad["window"]} samples): {len(ad["designs"])} '
              f're-designs; delay estimate error max '
              f'{"-" if err is None else f"{err:.4f} T"}; design in use at the realised delay: '
              f'largest |z| max {_num(ad["radius_max"])}, '
              + ('never unstable' if unstable is None else f'unstable from t = {unstable:.6g} s'))
        for d in ad['designs'][:3] + (['...'] if len(ad['designs']) > 4 else []) + (
                ad['designs'][-1:] if len(ad['designs']) > 3 else []):
            if d == '...':
                print('  ...')
                continue
            pr = d['predicted_radius']
            print(f'  t = {d["t"]:9.4f} s  advance {d["advance"]:.4f}  predicted largest |z| '
                  f'{"-" if pr is None else f"{pr:.4f}"}')
    win = res.get('windows')
    if win and win['t']:
        print(f'windowed roots ({win["window"]} samples, {len(win["t"])} windows): largest |z| '
              'identified / predicted')
        for k in np.linspace(0, len(win['t']) - 1, min(8, len(win['t']))).astype(int):
            ident = win['identified_radius'][k]
            mq = '' if win['mq'][k] is None else f'M_Q = {win["mq"][k]:+.4f}  '
            print(f'  t = {win["t"][k]:9.4f} s  {mq}'
                  f'{"-" if ident is None else f"{ident:.5f}":>8} / '
                  f'{win["predicted_radius"][k]:.5f}')
    ident = 'stable' if res['stable'] else 'UNSTABLE'
    if is_verdict(res['verdict']):
        print(f'verdict: {res["verdict"]}' + (' (overload)' if res['overload'] else ''))
    else:
        print(f'verdict: {res["verdict"]} (the identified stretch alone looks {ident}'
              f'{", overload" if res["overload"] else ""}; not a verdict on the whole run)')
    return code


def _s_text(s):
    """Format a root s = [re, im]: six decimals below 100 (1/s), else seven digits."""
    re, im = (f'{v:+.6f}' if abs(v) < 100 else f'{v:+.7g}' for v in s)
    return f'{re:>10} {im:>10}j'


def _why_none(res):
    """Say why an analysis identified no root."""
    ex = res.get('excitation') or {}
    src = ex.get('identified_from', '')
    if src.startswith('nothing'):
        return ('every one of them is the response to the excitation, none a free response; '
                "the verdict is the exact model's")
    return ('no mode stands out of the samples above their relative tolerance '
            f'{res["identified"]["rel_tol"]:g}: the response had decayed, or was too small')


def _principal(roots, loop):
    """
    Tell for each exact root whether it is principal: the sampled image of a continuous one.

    The roots say so themselves, except those of a plant with a continuous law (the
    structure a real-time hybrid test integrates), which have no locus to follow: there the
    root nearest exp(s T) of each root s of the continuous loop (plant and law, no sampling,
    no delay) is principal, and the others (the delay's and the compensator's) are extra.
    """
    flags = [bool(r['principal']) for r in roots]
    if any(flags) or loop.is_pitch or loop.model.law_continuous is None or not roots:
        return flags
    zc = np.exp(np.asarray(loop.continuous_roots(), dtype=complex) * loop.period)
    za = np.array([complex(*r['z']) for r in roots])
    dist = np.abs(za[:, None] - zc[None, :])
    used_a, used_c = set(), set()
    for k in np.argsort(dist, axis=None, kind='stable'):
        i, c = divmod(int(k), zc.size)
        if i not in used_a and c not in used_c:
            used_a.add(i)
            used_c.add(c)
            flags[i] = True
    return flags


def _num(v):
    return '-' if v is None else f'{v:.4f}'


def _design_text(d, which=True):
    """Return ' (of the final design: ...)', the design a figure is of ('': as configured)."""
    if d['which'] == 'configured':
        return ''
    adv = '' if d['advance'] is None else f', advance {d["advance"]:.4f} T'
    what = f'{d["source"]}, {d["compensator"]}{adv}, tau/T = {d["tau_over_t"]:.6g}'
    return f' (of the {d["which"]} design: {what})' if which else f' ({what})'


def _margin_text(dm):
    """Return a delay margin as analyze prints it."""
    if not dm['nominal_stable']:
        return 'none (unstable at its own delay)'
    if dm['extra_delay_s'] is None:
        return f'no extra delay up to {dm["max_extra"]:g} T destabilises it'
    return f'{dm["extra_delay_s"]:.6g} s ({dm["extra_delay_over_t"]:.4f} T)'


def cmd_replay(args):
    """Republish a recording onto ROS, paced by its receipt times."""
    lo, hi = RATE_RANGE
    if not (math.isfinite(args.rate) and lo <= args.rate <= hi):
        raise UsageError(f'--rate must be {lo:g} .. {hi:g} (a speed factor), got {args.rate!r}')
    if not (math.isfinite(args.wait) and 0 <= args.wait <= REPLAY_MAX_WAIT):
        raise UsageError(f'--wait must be 0 .. {REPLAY_MAX_WAIT:g} s, got {args.wait!r}')
    lo, hi = DOMAIN_RANGE
    if args.domain is not None and not lo <= args.domain <= hi:
        raise UsageError(f'--domain must be a ROS domain id {lo}..{hi}, got {args.domain}')
    if args.live_viewers is not None and args.live is None:
        raise UsageError('--live-viewers is for --live')
    if args.live is not None:
        try:
            host, port = servable(args.live)
            viewers = check_viewers(MAX_VIEWERS if args.live_viewers is None
                                    else args.live_viewers)
        except LiveError as e:
            raise UsageError(str(e)) from None
        if args.domain is not None:
            raise UsageError('--domain is for the ROS replay; --live serves without ROS')

        def ready(p):
            print(f'serving {args.file} to Foxglove or Lichtblick at ws://'
                  f'{format_address(host, p)} (waiting up to {args.wait:g} s for a viewer; '
                  f'at most {viewers} at once)', flush=True)
        r = serve_recording(args.file, host, port, rate=args.rate, wait_viewer=args.wait,
                            on_ready=ready, max_viewers=viewers)
        print(f'served {r["served"]} messages from {args.file}: {r["line"]}')
        return 0
    n = replay(args.file, rate=args.rate, domain=args.domain, wait_subscribers=args.wait)
    print(f'replayed {n} messages from {args.file}')
    return 0


def register(sub):
    """Add ``analyze`` and ``replay`` to the subparsers ``sub``."""
    p = sub.add_parser('analyze', help='root and error analysis of a recording (no ROS needed)')
    p.add_argument('file', help='RUN.mcap')
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', help='write time histories and the s-plane to this PNG')
    p.add_argument('--force', action='store_true', help='replace an existing --plot')
    p.set_defaults(func=cmd_analyze)
    p = sub.add_parser('replay', help='republish a recording onto ROS (with /clock)')
    p.add_argument('file')
    p.add_argument('--rate', type=float, default=1.0,
                   help='speed factor against the recording (default 1; '
                        f'{RATE_RANGE[0]:g} .. {RATE_RANGE[1]:g})')
    p.add_argument('--domain', type=int, default=None, help='ROS domain (default: ROS_DOMAIN_ID)')
    p.add_argument('--wait', type=float, default=2.0,
                   help='seconds to wait for a subscriber (with --live: a viewer) before the '
                        f'first message (default 2, at most {REPLAY_MAX_WAIT:g})')
    p.add_argument('--live', metavar='[HOST:]PORT', nargs='?', default=None,
                   const=f'{DEFAULT_HOST}:{DEFAULT_PORT}',
                   help='serve the recording to Foxglove or Lichtblick over WebSocket instead '
                        f'of publishing it on ROS (default {DEFAULT_HOST}:{DEFAULT_PORT})')
    p.add_argument('--live-viewers', type=int, default=None, metavar='N',
                   help=f'with --live: viewers served at once (default {MAX_VIEWERS}, '
                        f'{VIEWERS_RANGE[0]}..{VIEWERS_RANGE[1]}); one more is refused')
    p.set_defaults(func=cmd_replay)


def _mq_text(mq):
    """' (M_Q = -0.5)' for the pitch plant's scheduled gain; '' when there is none."""
    return '' if mq is None else f' (M_Q = {mq:.4g})'
