"""``hybrid``: the project's command line.

Every bad input ends with one line on stderr and exit status 2 (no traceback).
"""

import argparse
import json
import math
import os
import sys

__all__ = ['main', 'UsageError', 'add_loop_options', 'loop_config_from_args']


from .errors import ToolError, UsageError
from .paths import check_out_dir, check_png


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{name} must be a number, got {text!r}') from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f'{name} must be finite, got {text!r}')
        return v
    return conv


def add_loop_options(p, mq_default=None):
    """The options every analysis and run command shares."""
    g = p.add_argument_group('loop')
    g.add_argument('--mq', type=_float('--mq'), default=mq_default, required=mq_default is None,
                   help='damping derivative M_Q (<= 0), e.g. -0.2, -1.0, -2.0')
    g.add_argument('--ma', type=_float('--ma'), default=-1.0, help='M_alpha (< 0), default -1')
    rate = g.add_mutually_exclusive_group()
    rate.add_argument('--samples-per-cycle', '-N', type=_float('--samples-per-cycle'),
                      help='samples per cycle N = 2 pi / (wn T)')
    rate.add_argument('--period', '-T', type=_float('--period'), help='sample period T (s)')
    g.add_argument('--tau-over-t', type=_float('--tau-over-t'), default=None,
                   help='computation delay tau/T (default 1, or 0 for ideal)')
    g.add_argument('--compensator', '-c', default='delay',
                   help='ideal, delay, linear, quadratic, munroe:taps=N,degree=Q[,advance=A], '
                        'coeffs:C0,C1,..., miura-iwata, foh, input, corrected:mq=X,ma=Y')
    g.add_argument('--alpha0', type=_float('--alpha0'), default=1.0, help='initial alpha (rad)')
    g.add_argument('--q0', type=_float('--q0'), default=0.0, help='initial Q (rad/s)')
    g.add_argument('--json', action='store_true', help='machine-readable output')


def loop_config_from_args(args, need_rate=True, default_n=20.0):
    from compensators import ConfigError, LoopConfig
    n, t = args.samples_per_cycle, args.period
    if n is None and t is None:
        if need_rate:
            raise UsageError('give --samples-per-cycle N or --period T')
        n = default_n
    try:
        return LoopConfig.make(args.mq, args.ma, samples_per_cycle=n, period=t,
                               tau_over_t=args.tau_over_t, compensator=args.compensator,
                               q0=args.q0, alpha0=args.alpha0)
    except ConfigError as e:
        raise UsageError(str(e)) from None


def _mq_list(text):
    """Comma-separated M_Q values; each finite and <= 0."""
    try:
        mqs = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise UsageError(f'--mqs must be a comma-separated list of numbers, got {text!r}') from None
    if not mqs:
        raise UsageError('--mqs must name at least one M_Q')
    for mq in mqs:
        if not math.isfinite(mq) or mq > 0:
            raise UsageError(f'--mqs values must be finite and <= 0, got {mq!r}')
    return mqs


def _pairs(arr):
    return [[float(v.real), float(v.imag)] for v in arr]


def cmd_roots(args):
    from compensators import roots
    cfg = loop_config_from_args(args)
    r = roots(cfg)
    wn = abs(r.s)
    with_damp = [(-v.real / abs(v)) if abs(v) > 0 else float('nan') for v in r.s]
    if args.json:
        print(json.dumps({'z': _pairs(r.z), 's': _pairs(r.s), 'principal': [bool(b) for b in r.principal],
                          'abs_z': [float(abs(v)) for v in r.z], 'stable': bool(r.stable),
                          'spectral_radius': r.spectral_radius,
                          'config': cfg.to_dict(), 'samples_per_cycle': cfg.samples_per_cycle,
                          'coeffs': [float(c) for c in cfg.coeffs]}))
        return 0
    print(f'{cfg.compensator.spec}: M_Q={cfg.mq:g} M_alpha={cfg.ma:g} N={cfg.samples_per_cycle:.4g} '
          f'samples/cycle (T={cfg.period:.6g} s) tau/T={cfg.tau_over_t:g} '
          f'c=[{", ".join(f"{c:.6g}" for c in cfg.coeffs)}]')
    print(f'{"kind":9} {"z":>26} {"|z|":>9} {"s":>28} {"wn":>9} {"zeta":>8}')
    for z, s, p, w, zt in zip(r.z, r.s, r.principal, wn, with_damp):
        print(f'{"principal" if p else "extra":9} {z.real:12.6f}{z.imag:+12.6f}j {abs(z):9.6f} '
              f'{s.real:13.6f}{s.imag:+13.6f}j {w:9.5f} {zt:8.4f}')
    sc = cfg.continuous_roots()
    print(f'continuous roots: {sc[0].real:.6f}{sc[0].imag:+.6f}j, {sc[1].real:.6f}{sc[1].imag:+.6f}j; '
          f'{"stable" if r.stable else "UNSTABLE"} (largest |z| = {r.spectral_radius:.6f})')
    return 0


def cmd_limit(args):
    from compensators import stability_limit
    cfg = loop_config_from_args(args, need_rate=False)
    r = stability_limit(cfg)
    if args.json:
        print(json.dumps({'samples_per_cycle': r['samples_per_cycle'], 'frequency': r['frequency'],
                          'unstable_everywhere': r['unstable_everywhere'], 'config': cfg.to_dict()}))
        return 0
    if r['samples_per_cycle'] is None:
        if r['unstable_everywhere']:
            print(f'{cfg.compensator.spec}: unstable even at 1000 samples/cycle')
        else:
            print(f'{cfg.compensator.spec}: stable at every rate from 2 to 1000 samples/cycle')
        return 0
    n = r['samples_per_cycle']
    print(f'{cfg.compensator.spec} (M_Q={cfg.mq:g}, tau/T={cfg.tau_over_t:g}): unstable below '
          f'{n:.2f} samples/cycle (T = {2 * math.pi / (cfg.wn * n):.5g} s); the crossing roots '
          f'oscillate at {r["frequency"]:.3f} rad/s ({r["frequency"] / cfg.wn:.2f} x wn)')
    return 0


def cmd_bound(args):
    from compensators import accuracy_bound
    cfg = loop_config_from_args(args, need_rate=False)
    if not 0 < args.tolerance < 1:
        raise UsageError(f'--tolerance must be between 0 and 1, got {args.tolerance!r}')
    r = accuracy_bound(cfg, tolerance=args.tolerance)
    if args.json:
        print(json.dumps(dict(r, config=cfg.to_dict(), tolerance=args.tolerance)))
        return 0
    if r['samples_per_cycle'] is None:
        msg = ('accurate at every rate from 2 to 1000 samples/cycle' if r['accurate_everywhere']
               else 'not within the tolerance even at 1000 samples/cycle')
        print(f'{cfg.compensator.spec}: {msg}')
        return 0
    print(f'{cfg.compensator.spec} (M_Q={cfg.mq:g}, tau/T={cfg.tau_over_t:g}): principal roots within '
          f'{100 * args.tolerance:g} % in wn and zeta, and stable, from {r["samples_per_cycle"]:.1f} '
          f'samples/cycle up')
    return 0


def cmd_locus(args):
    from compensators import ConfigError
    from .figures import locus_figure
    mqs = _mq_list(args.mqs)
    args.mq = mqs[0]
    cfg = loop_config_from_args(args, need_rate=False)
    check_png(args.out, '--out')
    try:
        locus_figure(cfg, mqs, args.out, plane=args.plane)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise ToolError(f'cannot write {args.out}: {e.strerror or e}') from None
    print(args.out)
    return 0


def cmd_filter(args):
    import numpy as np
    from compensators import frequency_response, noise_gain, nyquist_gain
    args.mq = -1.0 if args.mq is None else args.mq
    cfg = loop_config_from_args(args, need_rate=False)
    if cfg.compensator.kind != 'filter':
        raise UsageError(f'compensator {cfg.compensator.spec!r} is not an output filter; '
                         'use delay, linear, quadratic, munroe:... or coeffs:...')
    if not 2 <= args.points <= 10000:
        raise UsageError(f'--points must be 2..10000, got {args.points}')
    c = cfg.coeffs
    adv = cfg.tau_over_t + 0.5
    w = np.array([float(v) for v in np.linspace(0, np.pi, args.points)])
    fr = frequency_response(c, w, advance=adv)
    res = {'coeffs': [float(v) for v in c], 'advance': adv, 'noise_gain': noise_gain(c),
           'nyquist_gain': nyquist_gain(c), 'omega_t': w.tolist(), 'gain': fr['gain'].tolist(),
           'phase': fr['phase'].tolist(), 'phase_error': fr['phase_error'].tolist()}
    if args.json:
        print(json.dumps(res))
        return 0
    print(f'{cfg.compensator.spec}: c = [{", ".join(f"{v:.6g}" for v in c)}], ideal advance '
          f'{adv:g} steps (tau/T + 1/2)')
    print(f'noise gain sum c^2 = {res["noise_gain"]:.6g}; gain at Nyquist = {res["nyquist_gain"]:.6g}')
    print(f'{"omega T":>9} {"gain":>10} {"phase (deg)":>12} {"phase error vs advance (deg)":>29}')
    for wi, g, ph, pe in zip(w, fr['gain'], fr['phase'], fr['phase_error']):
        print(f'{wi:9.4f} {g:10.5f} {np.degrees(ph):12.3f} {np.degrees(pe):29.3f}')
    return 0


COMPARE = ('ideal', 'delay', 'linear', 'quadratic', 'miura-iwata', 'foh', 'input', 'corrected',
           'corrected:mq=0,ma=-0.5')


def cmd_compare(args):
    """Every compensator side by side: stability limit and accuracy bound per damping."""
    from compensators import ConfigError, LoopConfig, accuracy_bound, stability_limit
    mqs = _mq_list(args.mqs)
    comps = [c.strip() for c in args.compensators.split(',') if c.strip()] if args.compensators else COMPARE
    if not comps:
        raise UsageError('--compensators must not be empty')
    rows = []
    for comp in comps:
        for mq in mqs:
            try:
                cfg = LoopConfig.make(mq, args.ma, samples_per_cycle=20, compensator=comp,
                                      tau_over_t=0.0 if comp == 'ideal' else args.tau_over_t)
            except ConfigError as e:
                raise UsageError(str(e)) from None
            lim = stability_limit(cfg)
            bnd = accuracy_bound(cfg)
            rows.append({'name': comp, 'compensator': cfg.compensator.spec, 'mq': mq,
                         'limit': lim['samples_per_cycle'], 'frequency': lim['frequency'],
                         'unstable_everywhere': lim['unstable_everywhere'],
                         'bound': bnd['samples_per_cycle'],
                         'accurate_everywhere': bnd['accurate_everywhere']})
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f'tau/T = {args.tau_over_t:g} (ideal: 0), M_alpha = {args.ma:g}; samples/cycle below which the loop is '
          'unstable (crossing frequency) / from which the principal roots stay within 10 %')
    print('| compensator | ' + ' | '.join(f'M_Q = {m:g}: limit | bound' for m in mqs) + ' |')
    print('|---|' + '---:|---:|' * len(mqs))
    for comp in dict.fromkeys(r['name'] for r in rows):
        cells = []
        for m in mqs:
            r = next(x for x in rows if x['name'] == comp and x['mq'] == m)
            if r['limit'] is None:
                lim = 'unstable > 1000' if r['unstable_everywhere'] else 'stable 2..1000'
            else:
                lim = f'{r["limit"]:.1f} ({r["frequency"]:.2f} rad/s)'
            if r['bound'] is None:
                bnd = 'all 2..1000' if r['accurate_everywhere'] else '> 1000'
            else:
                bnd = f'{r["bound"]:.1f}'
            cells.append(f'{lim} | {bnd}')
        print(f'| {comp} | ' + ' | '.join(cells) + ' |')
    return 0


def cmd_paper(args):
    from .paper import write_paper
    check_out_dir(args.out, '--out')
    md, rows, secs = write_paper(args.out, figures=not args.no_figures, measured=args.measured)
    if args.json:
        print(json.dumps({'rows': rows, 'seconds': secs, 'out': args.out}))
    else:
        print(md)
        print(f'\n{sum(r["agrees"] for r in rows)}/{len(rows)} claims agree; table and figures in '
              f'{args.out} ({secs:.2f} s)')
    return 0


def build_parser():
    p = _Parser(prog='hybrid', description='Computation delay and its compensation in a hybrid loop.')
    sub = p.add_subparsers(dest='cmd', parser_class=_Parser)
    sub.required = True
    s = sub.add_parser('roots', help='every nonzero closed-loop root, principal or extra')
    add_loop_options(s)
    s.set_defaults(func=cmd_roots)
    s = sub.add_parser('limit', help='stability limit in samples per cycle')
    add_loop_options(s)
    s.set_defaults(func=cmd_limit)
    s = sub.add_parser('bound', help='accuracy bound (principal roots within 10 %%)')
    add_loop_options(s)
    s.add_argument('--tolerance', type=_float('--tolerance'), default=0.10)
    s.set_defaults(func=cmd_bound)
    s = sub.add_parser('locus', help='root-locus figure (PNG)')
    add_loop_options(s, mq_default=-1.0)
    s.add_argument('--mqs', default='-0.2,-1.0', help='comma-separated M_Q values, one locus each')
    s.add_argument('--plane', choices=('both', 's', 'z'), default='both')
    s.add_argument('--out', required=True, help='output PNG file')
    s.set_defaults(func=cmd_locus)
    s = sub.add_parser('filter', help='frequency response of an output filter (gain, phase, noise gain)')
    add_loop_options(s, mq_default=-1.0)
    s.add_argument('--points', type=int, default=9, help='frequencies from 0 to Nyquist (default 9)')
    s.set_defaults(func=cmd_filter)
    s = sub.add_parser('compare', help='every compensator side by side: stability limit and accuracy bound')
    s.add_argument('--mqs', default='-0.2,-1.0,-2.0', help='damping derivatives (default -0.2,-1.0,-2.0)')
    s.add_argument('--compensators', default=None, help='comma-separated names (default: all kinds)')
    s.add_argument('--ma', type=_float('--ma'), default=-1.0)
    s.add_argument('--tau-over-t', type=_float('--tau-over-t'), default=1.0)
    s.add_argument('--json', action='store_true')
    s.set_defaults(func=cmd_compare)
    s = sub.add_parser('paper', help="regenerate the paper's claims and figures")
    s.add_argument('--out', default='out/paper', help='output directory (default out/paper)')
    s.add_argument('--no-figures', action='store_true')
    s.add_argument('--measured', action='store_true',
                   help='also locate the stability limits with distributed lockstep runs')
    s.add_argument('--json', action='store_true')
    s.set_defaults(func=cmd_paper)
    try:
        from . import cli_run  # noqa: F401  (distributed-run commands, when present)
        cli_run.register(sub, add_loop_options)
    except ImportError:
        pass
    return p


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except UsageError as e:
        print(f'hybrid: error: {e}', file=sys.stderr)
        return 2
    except ToolError as e:
        print(f'hybrid: error: {e}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('hybrid: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:  # noqa: BLE001  (never a traceback; HYBRID_DEBUG=1 shows it)
        if os.environ.get('HYBRID_DEBUG'):
            raise
        print(f'hybrid: internal error: {type(e).__name__}: {" ".join(str(e).split())[:300]} '
              '(set HYBRID_DEBUG=1 for the traceback)', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
