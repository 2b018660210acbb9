"""
The paper's claims regenerated from the exact discrete model (and, optionally, runs).

Each claim is a :class:`Claim` with a key; a claim's quantity is computed from the exact
model for one case (M_Q, compensator) and set against the paper's figure.  With
``measured`` the stability limits (and their crossing frequencies) are also located by
distributed lockstep runs alone, matched to the claims by their case.
"""

from dataclasses import asdict, dataclass
import os
import time

from compensators import accuracy_bound, LoopConfig, RunConfig, stability_limit
from hybrid_common.files import write_text
import numpy as np

from .campaign import run_sweep
from .errors import ToolError
from .figures import locus_figure

__all__ = ['Claim', 'CLAIMS', 'claims', 'PAPER_FILES', 'paper_table', 'paper_table_measured',
           'write_paper']

#: what a claim measures: a stability limit, the crossing frequency there (rad/s, or in units
#: of wn), or the 10 % accuracy bound
QUANTITIES = {
    'limit': 'stability limit (samples/cycle)',
    'frequency': 'rad/s',
    'frequency_ratio': 'crossing frequency / wn',
    'bound': '10 % accuracy bound (samples/cycle)',
}


@dataclass(frozen=True)
class Claim:
    """One figure of the paper: ``quantity`` of the case (``mq``, ``compensator``)."""

    key: str
    text: str
    quantity: str
    mq: float
    compensator: str
    paper: float
    tolerance: float

    @property
    def case(self):
        """(M_Q, compensator): the loop the claim is about."""
        return (self.mq, self.compensator)


CLAIMS = (
    Claim('case3-limit', 'Case III (linear prediction), M_Q = -1.0', 'limit',
          -1.0, 'linear', 13, 0.10),
    Claim('case3-frequency', 'Case III (linear prediction), M_Q = -1.0: frequency of the '
          'crossing roots', 'frequency', -1.0, 'linear', 2.7, 0.10),
    Claim('case4-limit-0.2', 'Case IV (quadratic prediction), M_Q = -0.2', 'limit',
          -0.2, 'quadratic', 10, 0.10),
    Claim('case4-limit-1.0', 'Case IV (quadratic prediction), M_Q = -1.0', 'limit',
          -1.0, 'quadratic', 28, 0.10),
    Claim('case3-limit-2.0', 'Case III, unity damping M_Q = -2.0', 'limit',
          -2.0, 'linear', 25, 0.10),
    Claim('case1-bound-0.2', 'Case I (no delay), M_Q = -0.2', 'bound', -0.2, 'ideal', 160, 0.15),
    Claim('case1-bound-1.0', 'Case I (no delay), M_Q = -1.0', 'bound', -1.0, 'ideal', 21, 0.15),
    Claim('case2-bound-0.2', 'Case II (one-sample delay), M_Q = -0.2', 'bound',
          -0.2, 'delay', 520, 0.15),
    Claim('case2-bound-1.0', 'Case II (one-sample delay), M_Q = -1.0', 'bound',
          -1.0, 'delay', 64, 0.15),
    Claim('case3-bound-2.0', 'Case III, unity damping M_Q = -2.0 ("at least 30/cycle for '
          'adequate simulation")', 'bound', -2.0, 'linear', 30, 0.15),
    Claim('helicopter', 'Helicopter: quadratic prediction on the heavily damped airframe '
          '(M_Q = -1.0) oscillates at about 8x the natural frequency', 'frequency_ratio',
          -1.0, 'quadratic', 8, 0.15),
)


def _cfg(mq, comp, tau=None):
    return LoopConfig.make(mq, -1.0, samples_per_cycle=20, compensator=comp, tau_over_t=tau)


def _model_value(claim):
    cfg = _cfg(*claim.case)
    if claim.quantity == 'bound':
        return accuracy_bound(cfg).samples_per_cycle
    lim = stability_limit(cfg)
    if claim.quantity == 'limit':
        return lim.samples_per_cycle
    if lim.frequency is None:
        return None
    return lim.frequency if claim.quantity == 'frequency' else lim.frequency / cfg.wn


def claims(table=CLAIMS):
    """Every claim with the model's value: list of dicts (key, claim, kind, paper, ours, ...)."""
    rows = []
    for c in table:
        ours = _model_value(c)
        rows.append(dict(asdict(c), claim=c.text, kind=QUANTITIES[c.quantity], ours=ours,
                         agrees=ours is not None and abs(ours - c.paper) <= c.tolerance * c.paper))
    return rows


def paper_table(rows):
    """Markdown table of the claims."""
    lines = ['| claim | quantity | paper | ours | agrees (tolerance) |',
             '|---|---|---:|---:|---|']
    for r in rows:
        ours = 'none' if r['ours'] is None else f"{r['ours']:.2f}"
        ok = 'yes' if r['agrees'] else 'no'
        lines.append(f"| {r['claim']} | {r['kind']} | {r['paper']:g} | {ours} | "
                     f"{ok} ({100 * r['tolerance']:.0f} %) |")
    return '\n'.join(lines)


FIGURES = (
    ('fig4_case1_no_delay.png', 'ideal', 's', 'Figure 4 style: case I, no computation delay'),
    ('fig5_case2_delay.png', 'delay', 's', 'Figure 5 style: case II, one-sample delay'),
    ('fig6_case3_linear.png', 'linear', 's', 'Figure 6 style: case III, linear prediction'),
    ('fig7_case4_quadratic.png', 'quadratic', 's',
     'Figure 7 style: case IV, quadratic prediction'),
    ('fig8_case4_zplane.png', 'quadratic', 'z', 'Figure 8 style: case IV in the z-plane'),
)
#: the files ``write_paper`` writes
PAPER_FILES = ('paper.md',) + tuple(f[0] for f in FIGURES)


def write_paper(out_dir, figures=True, measured=False):
    """
    Compute the claims, write ``paper.md`` and the figures into ``out_dir``.

    With ``measured`` the stability limits are also located by distributed lockstep runs.
    Returns (markdown text, rows, seconds).
    """
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    rows = claims()
    if measured:
        add_measured(rows, out_dir)
        md = paper_table_measured(rows)
    else:
        md = paper_table(rows)
    if figures:
        for name, comp, plane, title in FIGURES:
            base = _cfg(-1.0, comp)
            locus_figure(base, (-0.2, -1.0), os.path.join(out_dir, name), title=title,
                         plane=plane)
    write_text(os.path.join(out_dir, 'paper.md'), md + '\n', force=True)    # the command checked
    return md, rows, time.perf_counter() - t0


def _no_failed_run(results, comp, mq):
    """Raise ToolError naming the first failed run: a measurement never skips one."""
    bad = [r for r in results if r.get('error')]
    if bad:
        raise ToolError(f'measuring the {comp} limit at M_Q = {mq:g}: the run at '
                        f'{bad[0]["n"]:g} samples/cycle failed: {bad[0]["error"]}')


def _measure_limit(mq, comp, paper, out_dir, resolution=0.25):
    """
    Locate a stability limit by distributed lockstep runs alone (bracket, then bisect).

    The first grid spans the paper's own figure +-40 %; every verdict comes from a
    recording's identified roots (and overload), never from the model, and a failed run
    ends the measurement (ToolError).  Returns (limit, frequency of the identified dominant
    root there, runs); the limit is None if the runs do not bracket it.
    """
    base = RunConfig(loop=_cfg(mq, comp), clock='lockstep', cycles=12.0, fine_steps=10)
    grid = sorted({round(v * 4) / 4 for v in np.linspace(0.6 * paper, 1.4 * paper, 5)})
    res, _ = run_sweep(base, grid, out_dir, progress=False, force=True)
    _no_failed_run(res, comp, mq)
    seen = {r['n']: r for r in res}

    def bracket():
        ns = sorted(seen)
        uns = [n for n in ns if not seen[n]['stable']]
        if not uns:
            return None, None
        u = max(uns)
        st = [n for n in ns if n > u and seen[n]['stable']]
        return u, (min(st) if st else None)
    u, s = bracket()
    while u is not None and s is not None and s - u > resolution:
        mid = 0.5 * (u + s)
        r, _ = run_sweep(base, [mid], out_dir, progress=False, force=True)
        _no_failed_run(r, comp, mq)
        seen[r[0]['n']] = r[0]
        u, s = bracket()
    if u is None or s is None:
        return None, None, len(seen)
    dom = seen[u].get('dominant') or {}
    freq = abs(dom['identified'][1]) if dom else None
    return 0.5 * (u + s), freq, len(seen)


def add_measured(rows, out_dir):
    """
    Fill ``measured`` for the stability-limit and crossing-frequency rows from runs.

    One measurement per case with a stability-limit claim; the accuracy bounds stay
    model-only (``measured`` None).  Returns the number of runs.
    """
    found, runs = {}, 0
    for c in CLAIMS:
        if c.quantity == 'limit' and c.case not in found:
            sub = os.path.join(out_dir, 'measured', f'{c.compensator}_{-c.mq:g}')
            found[c.case] = _measure_limit(c.mq, c.compensator, c.paper, sub)
            runs += found[c.case][2]
    for r in rows:
        got = found.get((r['mq'], r['compensator']))
        r['measured'] = None
        if got is None or r['quantity'] == 'bound':
            continue
        limit, freq, _ = got
        if r['quantity'] == 'limit':
            r['measured'] = limit
        elif freq is not None:
            wn = _cfg(r['mq'], r['compensator']).wn
            r['measured'] = freq if r['quantity'] == 'frequency' else freq / wn
    return runs


def paper_table_measured(rows):
    """Markdown table of the claims with the measured column."""
    lines = ['| claim | quantity | paper | ours (model) | measured (distributed runs) '
             '| agrees (tolerance) |',
             '|---|---|---:|---:|---:|---|']
    for r in rows:
        ours = 'none' if r['ours'] is None else f"{r['ours']:.2f}"
        m = r.get('measured')
        ms = 'model only' if m is None else f'{m:.2f}'
        ok = 'yes' if r['agrees'] else 'no'
        lines.append(f"| {r['claim']} | {r['kind']} | {r['paper']:g} | {ours} | {ms} | "
                     f"{ok} ({100 * r['tolerance']:.0f} %) |")
    return '\n'.join(lines)
