"""Exact-analysis commands (no ROS): roots, limit, bound, margin, locus, filter, response, etc."""

import json
import math
import os

from compensators import (accuracy_bound, ConfigError, frequency_response, LoopConfig, noise_gain,
                          nyquist_gain, roots, stability_limit)
from compensators.compensator import STANDARD_COMPENSATORS, standard_compensators
from compensators.loop import excitation_response
from compensators.rates import (complex_pairs, delay_margin, limit_and_bands, MAX_EXTRA_DELAY,
                                stable_bands)
import numpy as np

from ..args import (add_loop_options, check_out_dir, check_png, check_results,
                    model_config_from_args, mq_list, number)
from ..errors import ToolError, UsageError
from ..figures import locus_figure
from ..paper import PAPER_FILES, write_paper

__all__ = ['COMPARE', 'register']


def _complex_text(values):
    return ', '.join(f'{v.real:.6f}{v.imag:+.6f}j' for v in values)


def _continuous_label(cfg):
    """Name the continuous loop of ``cfg``: the plant closed with its law, unsampled."""
    if cfg.is_pitch:
        return 'the pitch plant with M = M_Q Q + M_alpha alpha'
    law = 'its continuous law' if cfg.model.law_continuous is not None else 'its law'
    return f'plant {cfg.plant.name} with {law}'


def continuous_warning(cfg):
    """
    Return the line that says the continuous loop itself is unstable (None if it is not).

    The continuous loop is the plant closed with its law, with no sampling and no delay: if
    it grows, no sample rate makes the sampled loop its faithful copy, and every figure of
    the sampled loop is about a loop whose ideal is unstable.
    """
    if cfg.continuous_stable is not False:
        return None
    s = cfg.continuous_roots()
    worst = s[int(np.argmax(s.real))]
    return (f'UNSTABLE continuous loop: {_continuous_label(cfg)}, without sampling or delay, '
            f'has a growing root {worst.real:.6g}{worst.imag:+.6g}j (1/s)')


def cmd_roots(args):
    """Print every nonzero closed-loop root at one rate."""
    cfg = model_config_from_args(args, 'roots')
    r = roots(cfg)
    wn = abs(r.s)
    with_damp = [(-v.real / abs(v)) if abs(v) > 0 else float('nan') for v in r.s]
    sc = cfg.continuous_roots()
    c_stable = cfg.continuous_stable
    if args.json:
        print(json.dumps(dict(r.to_dict(), config=cfg.to_dict(),
                              samples_per_cycle=cfg.samples_per_cycle,
                              coeffs=[float(c) for c in cfg.coeffs],
                              continuous_roots=complex_pairs(sc),
                              continuous_stable=c_stable)))
        return 0
    warn = continuous_warning(cfg)
    if warn:
        print(warn)
    print(f'{cfg.compensator.spec}: {cfg.plant_text} '
          f'N={cfg.samples_per_cycle:.4g} samples/cycle (T={cfg.period:.6g} s) '
          f'tau/T={cfg.tau_over_t:g} c=[{", ".join(f"{c:.6g}" for c in cfg.coeffs)}]')
    print(f'{"kind":9} {"z":>26} {"|z|":>9} {"s":>28} {"wn":>9} {"zeta":>8}')
    for z, s, p, w, zt in zip(r.z, r.s, r.principal, wn, with_damp):
        print(f'{"principal" if p else "extra":9} {z.real:12.6f}{z.imag:+12.6f}j {abs(z):9.6f} '
              f'{s.real:13.6f}{s.imag:+13.6f}j {w:9.5f} {zt:8.4f}')
    sampled = (f'sampled loop {"stable" if r.stable else "UNSTABLE"} '
               f'(largest |z| = {r.spectral_radius:.6f})')
    if c_stable is None:
        print(f"plant roots with the law's direct gains (its law is discrete: no continuous "
              f'loop): {_complex_text(sc)}; {sampled}')
    else:
        print(f'continuous loop roots: {_complex_text(sc)} '
              f'({"stable" if c_stable else "UNSTABLE"}); {sampled}')
    return 0


def _bands_text(bands):
    return ', '.join(f'{lo:.2f}-{hi:.2f}' for lo, hi in bands)


def cmd_limit(args):
    """Print the stability limit in samples per cycle, and every stable and unstable band."""
    cfg = model_config_from_args(args, 'limit', need_rate=False)
    r, bands = limit_and_bands(cfg)
    stable = stable_bands(bands, r.n_min, r.n_max)
    if args.json:
        print(json.dumps(dict(r.to_dict(), unstable_bands=[list(b) for b in bands],
                              stable_bands=[list(b) for b in stable],
                              continuous_stable=cfg.continuous_stable, config=cfg.to_dict())))
        return 0
    warn = continuous_warning(cfg)
    head = f'{cfg.compensator.spec} ({cfg.short_label}, tau/T={cfg.tau_over_t:g})'
    rng = f'from {r.n_min:g} to {r.n_max:g} samples/cycle'
    if warn:
        print(warn)
    if r.unstable_everywhere:
        print(f'{head}: unstable at every rate {rng}')
        return 0
    if r.stable_everywhere:
        print(f'{cfg.compensator.spec}: stable at every rate {rng}')
        return 0

    def crossing(n, freq, where=''):
        return (f'{n:.2f} samples/cycle (T = {2 * math.pi / (cfg.wn * n):.5g} s){where}; the '
                f'crossing roots oscillate at {freq:.3f} rad/s ({freq / cfg.wn:.2f} x wn)')

    above = None
    if r.unstable_above is not None:
        above = 'unstable above ' + crossing(r.unstable_above, r.frequency_above,
                                             f', up to the {r.n_max:g} searched')
    if r.samples_per_cycle is not None:
        print(f'{head}: unstable below {crossing(r.samples_per_cycle, r.frequency)}')
        if above:
            print(f'  and {above}')
    else:
        print(f'{head}: {above}')
    if above:
        print(f'  stable in {_bands_text(stable)} samples/cycle only; unstable in '
              f'{_bands_text(bands)} ({rng} searched)')
    elif len(bands) > 1 or bands[-1][0] > r.n_min:
        print(f'  not unstable at every lower rate: unstable in {_bands_text(bands)} '
              f'samples/cycle only, stable at every other rate from {r.n_min:g} to {r.n_max:g}')
    return 0


def _margin_row(cfg):
    r = delay_margin(cfg)
    return dict(r.to_dict(), compensator=cfg.compensator.spec, tau_over_t=cfg.tau_over_t,
                period=cfg.period)


def _margin_text(r):
    if not r['nominal_stable']:
        return 'unstable already at its own delay'
    if r['extra_delay_over_t'] is None:
        return f'stable for every extra delay up to {r["max_extra"]:g} T'
    return (f'{r["extra_delay_over_t"]:.4f} T = {r["extra_delay_s"]:.5g} s of extra delay '
            f'(crossing at {r["frequency"]:.3f} rad/s)')


def cmd_margin(args):
    """Print the delay margin: the extra link delay the loop takes before it turns unstable."""
    cfg = model_config_from_args(args, 'margin')
    if args.all:
        rows = []
        for comp in standard_compensators(cfg):
            try:
                one = cfg.for_compensator(comp)
            except ConfigError as e:
                raise UsageError(str(e)) from None
            rows.append(_margin_row(one))
        if args.json:
            print(json.dumps({'margins': rows, 'config': cfg.to_dict()}))
            return 0
        print(f'{cfg.plant_text}, {cfg.samples_per_cycle:.4g} '
              'samples/cycle, '
              f'tau/T = {cfg.tau_over_t:g} (ideal: 0); each compensator as designed for its '
              'delay:')
        for r in rows:
            print(f'  {r["compensator"]:<24} {_margin_text(r)}')
        return 0
    r = _margin_row(cfg)
    if args.json:
        print(json.dumps(dict(r, config=cfg.to_dict())))
        return 0
    print(f'{cfg.compensator.spec} ({cfg.short_label}, {cfg.samples_per_cycle:.4g} samples/cycle, '
          f'tau/T={cfg.tau_over_t:g}): {_margin_text(r)}')
    return 0


def cmd_bound(args):
    """Print the accuracy bound in samples per cycle."""
    cfg = model_config_from_args(args, 'bound', need_rate=False)
    if not 0 < args.tolerance < 1:
        raise UsageError(f'--tolerance must be between 0 and 1, got {args.tolerance!r}')
    if cfg.model.dynamic_law:
        raise UsageError(f'bound follows the principal roots from the continuous ones; plant '
                         f'{cfg.plant.name} has a law with states of its own, whose sampled '
                         'roots are not tracked (hybrid roots and limit take it)')
    r = accuracy_bound(cfg, tolerance=args.tolerance)
    if args.json:
        print(json.dumps(dict(r.to_dict(), config=cfg.to_dict())))
        return 0
    if r.samples_per_cycle is None:
        msg = (f'accurate at every rate from {r.n_min:g} to {r.n_max:g} samples/cycle'
               if r.accurate_everywhere
               else f'not within the tolerance even at {r.n_max:g} samples/cycle')
        print(f'{cfg.compensator.spec}: {msg}')
        return 0
    print(f'{cfg.compensator.spec} ({cfg.short_label}, tau/T={cfg.tau_over_t:g}): principal roots '
          f'within {100 * args.tolerance:g} % in wn and zeta, and stable, from '
          f'{r.samples_per_cycle:.1f} samples/cycle up')
    return 0


def cmd_locus(args):
    """Draw root loci over samples per cycle to a PNG (several M_Q for the pitch plant)."""
    if args.plant in (None, 'pitch'):
        mqs = mq_list(args.mqs if args.mqs is not None else '-0.2,-1.0')
        args.mq = mqs[0]
    elif args.mqs is not None:
        raise UsageError('--mqs is for the pitch plant (one locus per M_Q); another plant '
                         'draws its own loop (vary a parameter with --set, or use hybrid atlas)')
    else:
        mqs, args.mq = None, None
    cfg = model_config_from_args(args, 'locus', need_rate=False)
    check_png(args.out, '--out', args.force)
    try:
        locus_figure(cfg, mqs, args.out, plane=args.plane)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise ToolError(f'cannot write {args.out}: {e.strerror or e}') from None
    print(args.out)
    return 0


def cmd_filter(args):
    """Print an output filter's frequency response, noise gain and Nyquist gain."""
    if args.plant in (None, 'pitch'):
        args.mq = -1.0 if args.mq is None else args.mq
    else:
        args.mq = None                   # the parser's default; a filter is the plant's own
    cfg = model_config_from_args(args, 'filter', need_rate=False)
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
           'nyquist_gain': nyquist_gain(c), 'omega_t': w.tolist(),
           'gain': fr['gain'].tolist(), 'phase': fr['phase'].tolist(),
           'phase_error': fr['phase_error'].tolist()}
    if args.json:
        print(json.dumps(res))
        return 0
    print(f'{cfg.compensator.spec}: c = [{", ".join(f"{v:.6g}" for v in c)}], ideal advance '
          f'{adv:g} steps (tau/T + 1/2)')
    print(f'noise gain sum c^2 = {res["noise_gain"]:.6g}; '
          f'gain at Nyquist = {res["nyquist_gain"]:.6g}')
    print(f'{"omega T":>9} {"gain":>10} {"phase (deg)":>12} {"phase error vs advance (deg)":>29}')
    for wi, g, ph, pe in zip(w, fr['gain'], fr['phase'], fr['phase_error']):
        print(f'{wi:9.4f} {g:10.5f} {np.degrees(ph):12.3f} {np.degrees(pe):29.3f}')
    return 0


#: frequencies ``response`` takes at most (--freqs or --points)
MAX_FREQS = 10000


def _response_freqs(args, cfg):
    nyq = 0.5 / cfg.period
    if args.freqs:
        if args.points is not None:
            raise UsageError('give --freqs or --points, not both (--points spaces frequencies '
                             'when --freqs names none)')
        texts = args.freqs.split(',')
        if len(texts) > MAX_FREQS:
            raise UsageError(f'--freqs names {len(texts)} frequencies, more than {MAX_FREQS}')
        try:
            f = [float(v) for v in texts]
        except ValueError:
            raise UsageError(f'--freqs takes comma-separated frequencies in Hz, got '
                             f'{args.freqs!r:.80}') from None
        if not f or any(not (math.isfinite(v) and 0 <= v < nyq) for v in f):
            raise UsageError(f'--freqs must be finite, in 0 .. {nyq:g} Hz (below the Nyquist '
                             f'frequency of T), got {args.freqs!r:.80}')
        seen = set()
        for v in f:
            if v in seen:
                raise UsageError(f'--freqs gives {v:g} Hz twice')
            seen.add(v)
        return np.array(f)
    points = 12 if args.points is None else args.points
    if not 2 <= points <= MAX_FREQS:
        raise UsageError(f'--points must be 2..{MAX_FREQS}, got {points}')
    fn = cfg.wn / (2.0 * math.pi)
    return np.geomspace(min(0.1 * fn, 0.45 * nyq), 0.45 * nyq, points)


def cmd_response(args):
    """Print the sampled loop's frequency response from its excitation to every quantity."""
    cfg = model_config_from_args(args, 'response')
    if not cfg.excited:
        raise UsageError("response is the loop's response to its excitation: give --excite "
                         '(and a plant whose document declares where it enters)')
    f = _response_freqs(args, cfg)
    r = roots(cfg)
    if not r.stable:
        raise ToolError(f'the loop is unstable (largest |z| = {r.spectral_radius:.6f}): it has '
                        'no steady-state response to a sinusoid')
    resp = excitation_response(cfg, f)
    names = list(resp)
    if args.json:
        print(json.dumps({'config': cfg.to_dict(), 'freqs_hz': f.tolist(),
                          'response': {k: {'gain': np.abs(v).tolist(),
                                           'phase_deg': np.degrees(np.angle(v)).tolist()}
                                       for k, v in resp.items()},
                          'spectral_radius': r.spectral_radius}))
        return 0
    name, unit = cfg.model.excitation
    print(f'{cfg.compensator.spec}: {cfg.plant_text} T={cfg.period:.6g} s tau/T='
          f'{cfg.tau_over_t:g}; response per unit of {name} ({unit or "no unit"}): gain, '
          f'phase in degrees; largest |z| = {r.spectral_radius:.6f}')
    print(f'{"f (Hz)":>10} ' + ' '.join(f'{k:>21}' for k in names))
    for i, fi in enumerate(f):
        cells = [f'{abs(resp[k][i]):11.5g} {math.degrees(np.angle(resp[k][i])):+9.2f}'
                 for k in names]
        print(f'{fi:10.4g} ' + ' '.join(cells))
    return 0


COMPARE = STANDARD_COMPENSATORS


def cmd_compare(args):
    """Print every compensator side by side: stability limit and accuracy bound per damping."""
    mqs = mq_list(args.mqs)
    comps = COMPARE
    if args.compensators:
        comps = [c.strip() for c in args.compensators.split(',') if c.strip()]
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
                         'limit': lim.samples_per_cycle, 'frequency': lim.frequency,
                         'unstable_everywhere': lim.unstable_everywhere,
                         'unstable_above': lim.unstable_above,
                         'bound': bnd.samples_per_cycle,
                         'accurate_everywhere': bnd.accurate_everywhere})
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f'tau/T = {args.tau_over_t:g} (ideal: 0), M_alpha = {args.ma:g}; samples/cycle below '
          'which the loop is unstable (crossing frequency) / from which the principal roots '
          'stay within 10 %')
    print('| compensator | ' + ' | '.join(f'M_Q = {m:g}: limit | bound' for m in mqs) + ' |')
    print('|---|' + '---:|---:|' * len(mqs))
    for comp in dict.fromkeys(r['name'] for r in rows):
        cells = []
        for m in mqs:
            r = next(x for x in rows if x['name'] == comp and x['mq'] == m)
            if r['unstable_everywhere']:
                lim = 'unstable 2..1000'
            elif r['limit'] is None:
                lim = 'stable 2..1000' if r['unstable_above'] is None else 'stable below'
            else:
                lim = f'{r["limit"]:.1f} ({r["frequency"]:.2f} rad/s)'
            if r['unstable_above'] is not None:
                lim += f', unstable > {r["unstable_above"]:.1f}'
            if r['bound'] is None:
                bnd = 'all 2..1000' if r['accurate_everywhere'] else '> 1000'
            else:
                bnd = f'{r["bound"]:.1f}'
            cells.append(f'{lim} | {bnd}')
        print(f'| {comp} | ' + ' | '.join(cells) + ' |')
    return 0


def cmd_paper(args):
    """Regenerate the paper's claims (and figures) into a directory."""
    check_out_dir(args.out, '--out')
    check_results([os.path.join(args.out, name) for name in PAPER_FILES], args.force)
    md, rows, secs = write_paper(args.out, figures=not args.no_figures, measured=args.measured)
    if args.json:
        print(json.dumps({'rows': rows, 'seconds': secs, 'out': args.out}))
    else:
        print(md)
        print(f'\n{sum(r["agrees"] for r in rows)}/{len(rows)} claims agree; table and figures '
              f'in {args.out} ({secs:.2f} s)')
    return 0


def register(sub):
    """Add the exact-analysis commands to the subparsers ``sub``."""
    s = sub.add_parser('roots', help='every nonzero closed-loop root, principal or extra')
    add_loop_options(s)
    s.set_defaults(func=cmd_roots)
    s = sub.add_parser('limit', help='stability limit in samples per cycle')
    add_loop_options(s)
    s.set_defaults(func=cmd_limit)
    s = sub.add_parser('bound', help='accuracy bound (principal roots within 10 %%)')
    add_loop_options(s)
    s.add_argument('--tolerance', type=number('--tolerance'), default=0.10)
    s.set_defaults(func=cmd_bound)
    s = sub.add_parser('margin', help='delay margin: the extra link delay (on top of tau) before '
                       'the loop turns unstable, its compensator kept as designed for tau')
    add_loop_options(s)
    s.add_argument('--all', action='store_true',
                   help='every compensator of `hybrid compare` at this rate and delay')
    s.set_defaults(func=cmd_margin, max_extra=MAX_EXTRA_DELAY)
    s = sub.add_parser('locus', help='root-locus figure (PNG)')
    add_loop_options(s, mq_default=-1.0)
    s.add_argument('--mqs', default=None,
                   help='the pitch plant: comma-separated M_Q values, one locus each (default '
                        '-0.2,-1.0); another plant draws its one loop')
    s.add_argument('--plane', choices=('both', 's', 'z'), default='both')
    s.add_argument('--out', required=True, help='output PNG file')
    s.add_argument('--force', action='store_true', help='replace an existing --out')
    s.set_defaults(func=cmd_locus)
    s = sub.add_parser('filter',
                       help='frequency response of an output filter (gain, phase, noise gain)')
    add_loop_options(s, mq_default=-1.0)
    s.add_argument('--points', type=int, default=9,
                   help='frequencies from 0 to Nyquist (default 9)')
    s.set_defaults(func=cmd_filter)
    s = sub.add_parser('response',
                       help="the sampled loop's frequency response from its excitation to every "
                            'state, m and y (gain and phase; --excite)')
    add_loop_options(s)
    s.add_argument('--freqs', default='', help='comma-separated frequencies in Hz (default: '
                   '--points log-spaced from a tenth of the natural frequency to 0.45 Nyquist)')
    s.add_argument('--points', type=int, default=None, help='frequencies (default 12)')
    s.set_defaults(func=cmd_response)
    s = sub.add_parser('compare',
                       help='every compensator side by side: stability limit and accuracy bound')
    s.add_argument('--mqs', default='-0.2,-1.0,-2.0',
                   help='damping derivatives (default -0.2,-1.0,-2.0)')
    s.add_argument('--compensators', default=None,
                   help='comma-separated names (default: all kinds)')
    s.add_argument('--ma', type=number('--ma'), default=-1.0)
    s.add_argument('--tau-over-t', type=number('--tau-over-t'), default=1.0)
    s.add_argument('--json', action='store_true')
    s.set_defaults(func=cmd_compare)
    s = sub.add_parser('paper', help="regenerate the paper's claims and figures")
    s.add_argument('--out', default='out/paper', help='output directory (default out/paper)')
    s.add_argument('--no-figures', action='store_true')
    s.add_argument('--force', action='store_true', help="replace the paper's files in --out")
    s.add_argument('--measured', action='store_true',
                   help='also locate the stability limits with distributed lockstep runs')
    s.add_argument('--json', action='store_true')
    s.set_defaults(func=cmd_paper)
