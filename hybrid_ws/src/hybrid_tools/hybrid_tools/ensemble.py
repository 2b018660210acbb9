"""
Ensembles: one excited loop over perturbed plants, each compensator on every plant.

The plant's parameters are drawn by a seeded Latin hypercube (``scipy.stats.qmc``) over stated
ranges; every (point, compensator) is a real run recorded under a name of its own
(``runs/<compensator>/p<k>.mcap``) and analysed from its recording, locally or on a Dask
cluster through the campaign layer (:func:`~hybrid_tools.campaign.run_points`: its domains,
its clean-up on interrupt, its refusal to overwrite).  The robustness figure the RTHS
literature reports is per compensator the mean, standard deviation and maximum of J2 over the
ensemble; every criterion's statistics are kept too.
"""

from dataclasses import dataclass, replace
import hashlib
import math
import os
import re

from compensators import ConfigError
import numpy as np
from scipy.stats import qmc

__all__ = ['EnsembleError', 'Perturbation', 'parse_perturbations', 'BENCHMARK_PERTURBATIONS',
           'ensemble_points', 'ensemble_runs', 'ensemble_stats', 'ensemble_table',
           'ensemble_path', 'compensator_folder', 'MAX_SEED']

#: the benchmark's perturbed parameters, +-2 of its standard deviations (F1_input_file.m:
#: ke 50e3 N/m, beta1 3.3, beta2 3.3e3, a3 1.3)
BENCHMARK_PERTURBATIONS = ('ke=1090e3:1290e3', 'beta1=418.4:431.6', 'beta2=93376:106576',
                           'a3=0.7:5.9')
#: the most points an ensemble may have
MAX_POINTS = 500
#: the largest seed of the hypercube (a 64-bit signed integer's range, as the rig's seed)
MAX_SEED = 2 ** 63 - 1


class EnsembleError(ValueError):
    """An ensemble's ranges or size are unusable; one line says which (the command: exit 2)."""


@dataclass(frozen=True)
class Perturbation:
    """One parameter's range: ``name=LO:HI`` (uniform in the hypercube's strata)."""

    name: str
    lo: float
    hi: float


def parse_perturbations(texts, loop):
    """Return the :class:`Perturbation` of each ``NAME=LO:HI``, checked against the plant."""
    names = loop.plant.parameter_names
    out = []
    for text in texts:
        m = re.fullmatch(r'\s*([A-Za-z_]\w*)\s*=\s*([^:]+):([^:]+)\s*', text)
        if not m:
            raise EnsembleError(f'--perturb takes NAME=LO:HI, got {text!r}')
        name = m.group(1)
        if loop.is_pitch or name not in names:
            raise EnsembleError(f'--perturb: plant {loop.plant.name} has no parameter {name!r} '
                                f'(parameters: {", ".join(names) or "none"})')
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise EnsembleError(f'--perturb {name}: LO and HI must be numbers, got {text!r}') \
                from None
        if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(hi - lo)) \
                or not lo < hi:
            raise EnsembleError(f'--perturb {name}: needs finite LO < HI (and HI - LO finite), '
                                f'got {lo!r}:{hi!r}')
        if any(p.name == name for p in out):
            raise EnsembleError(f'--perturb {name} is given twice')
        out.append(Perturbation(name, lo, hi))
    if not out:
        raise EnsembleError('an ensemble needs at least one --perturb NAME=LO:HI')
    return tuple(out)


def ensemble_points(perturbations, n, seed):
    """Return the Latin hypercube's ``n`` points as dicts name -> value (seeded)."""
    if not 1 <= n <= MAX_POINTS:
        raise EnsembleError(f'--points must be 1..{MAX_POINTS}, got {n}')
    if not 0 <= seed <= MAX_SEED:
        raise EnsembleError(f'--seed must be a whole number 0..2^63-1, got {seed}')
    unit = qmc.LatinHypercube(d=len(perturbations), seed=int(seed)).random(n)
    lo = np.array([p.lo for p in perturbations])
    hi = np.array([p.hi for p in perturbations])
    vals = qmc.scale(unit, lo, hi)
    return [{p.name: float(v[i]) for i, p in enumerate(perturbations)} for v in vals]


#: the longest readable part of a compensator's folder name (the digest follows a longer one)
_SLUG_MAX = 60


def compensator_folder(spec):
    """
    Return the folder name of compensator ``spec`` (canonical): a function of it, one-to-one.

    A spec of letters, digits and dots alone is its own name (``ats``, ``delay``); any other
    is shown with those characters (the rest as ``_``, at most 60) and followed by ``-`` and
    the first 12 hex digits of the spec's SHA-256, so ``coeffs:2.0,-1.0`` and
    ``coeffs:2.0,1.0`` never share a folder.
    """
    if re.fullmatch(r'[A-Za-z0-9.]{1,%d}' % _SLUG_MAX, spec) and not spec.startswith('.'):
        return spec
    shown = re.sub(r'[^A-Za-z0-9.]+', '_', spec).strip('_.')[:_SLUG_MAX]
    digest = hashlib.sha256(spec.encode()).hexdigest()[:12]
    return f'{shown}-{digest}' if shown else digest


def ensemble_path(out_dir, comp, k):
    """Return the recording path of point ``k`` under compensator ``comp``."""
    return os.path.join(out_dir, compensator_folder(comp), f'p{k:04d}.mcap')


def ensemble_runs(base, points, compensators):
    """
    Return (runs, keys): one run per (compensator, point) and its key ``(compensator, k)``.

    Every run is built (its loop and run configuration checked) here, before any starts; a
    point the loop cannot run raises :class:`~compensators.ConfigError` naming the point, its
    parameters and the compensator.  Run i records to ``ensemble_path(out, *keys[i])``.
    """
    runs, keys = [], []
    for comp in compensators:
        for k, pt in enumerate(points):
            try:
                loop = base.loop.replace(compensator=comp,
                                         plant_params=dict(base.loop.plant_params, **pt))
                runs.append(replace(base, loop=loop))
            except ConfigError as e:
                where = ', '.join(f'{n}={v:.6g}' for n, v in pt.items())
                raise ConfigError(f'ensemble point {k} ({where}), compensator {comp}: {e}') \
                    from None
            keys.append((comp, k))
    return runs, keys


def ensemble_stats(results, keys, compensators):
    """
    Return per compensator the mean, standard deviation and maximum of each criterion.

    ``std`` is the sample standard deviation (n - 1); a point that failed or has no criteria
    is counted in ``failed`` and left out.
    """
    out = {}
    for comp in compensators:
        rows = [r for r, (c, _) in zip(results, keys)
                if c == comp and r is not None and (r.get('criteria') or {}).get('J2')
                is not None]
        n_all = sum(1 for c, _ in keys if c == comp)
        st = {'points': len(rows), 'failed': n_all - len(rows)}
        for j in ('J1', 'J2', 'J3', 'J4', 'J5', 'J6', 'J7', 'J8', 'J9'):
            v = np.array([r['criteria'][j] for r in rows if r['criteria'][j] is not None])
            st[j] = ({'mean': float(v.mean()), 'std': float(v.std(ddof=1)) if v.size > 1
                      else 0.0, 'max': float(v.max())} if v.size else None)
        st['unstable'] = sum(1 for r in rows if r.get('verdict') == 'UNSTABLE')
        out[comp] = st
    return out


def ensemble_table(stats):
    """Return the ensemble's Markdown table (J2's mean, std, max first; then J1, J4)."""
    lines = ['| compensator | points | J2 mean % | J2 std % | J2 max % | J1 mean ms | J4 mean % '
             '| unstable |', '|---|---:|---:|---:|---:|---:|---:|---:|']
    for comp, st in stats.items():
        def f(j, k):
            return '-' if st[j] is None else f'{st[j][k]:.4g}'
        lines.append(f'| {comp} | {st["points"]} | {f("J2", "mean")} | {f("J2", "std")} | '
                     f'{f("J2", "max")} | {f("J1", "mean")} | {f("J4", "mean")} | '
                     f'{st["unstable"]} |')
    return '\n'.join(lines)
