"""
Named scenarios: a set of distributed runs told as one story, with one figure and numbers.

``helicopter`` is the paper's own: quadratic prediction at 16 samples per cycle is fine at
hover (light damping, M_Q = -0.2) and oscillates at top speed (M_Q = -1.0).  The damping rises
along a schedule, and the same loop runs three times: without the guard (it overloads), with
the guard's ``warn`` policy (how long before the overload it warned, in cycles) and with
``fallback:auto`` (the compensator it chose, when, and the error against the ideal solution).

``drift`` is a delay that moves: tau/T rises from one sample to two while the loop runs, for
the linear predictor at M_Q = -1 and the quadratic at M_Q = -0.2 (20 samples per cycle), each
with the computer's three adaptations (``none``, ``match``, ``model``) and the guard's
``warn`` policy beside it.  The exact model says which design stays stable: matching the
advance to the delay destabilises the linear predictor, keeping it fixed destabilises the
quadratic one, and the model's own choice keeps both stable.  The pitch loop is driven by a
pitch-moment sweep (:data:`DRIFT_EXCITATION`, on the pitch document with a disturbance input,
:data:`DRIFT_PLANT`) until the delay has nearly reached two samples, so that the loop is not at
rest when it matters; from then on it runs free, and the growth (or decay) of the design in use
is in the recorded samples and identified from them (``free``: matrix pencil over the free
samples at the last design), beside the model's crossing.

``rths-benchmark`` is the virtual RTHS benchmark (:mod:`compensators.benchmark`) driven by a
chirp and by a synthetic ground motion, without compensation, with linear prediction of the
computation delay and with the adaptive time series compensator: the criteria J1-J9 of each.

Each run is also checked against the reference simulation with the guard in the loop
(:func:`compensators.guard.simulate_guarded`) when it is a lockstep run.
"""

from dataclasses import dataclass
import json
import math
import os

from compensators import LoopConfig, RunConfig
from compensators.guard import simulate_guarded
from compensators.identify import (fit_residual, IdentificationError, identify_modes,
                                   scaled_channels)
from compensators.plant import PITCH
from compensators.schedule import DRIFT, HELICOPTER
from compensators.sim import simulate
from hybrid_common.files import write_text
import numpy as np

from .adaptreport import delay_track
from .analysis import analyze, free_start
from .campaign import run_points
from .errors import ToolError
from .figures import drift_figure, rths_figure, scenario_figure
from .launch import run_loop
from .meter import status
from .recording import read_recording
from .supervise import STALL_TIMEOUT

__all__ = ['Scenario', 'SCENARIOS', 'run_scenario', 'rths_table', 'scenario_paths', 'Variant',
           'RTHS_COMPENSATORS', 'RTHS_EXCITATIONS']


@dataclass(frozen=True)
class Variant:
    """
    One run of a scenario.

    Attributes
    ----------
    label : str
    slug : str
        Its recording is ``NAME_SLUG.mcap``.
    loop : dict
        Arguments of :meth:`compensators.LoopConfig.make` on top of the scenario's.
    run : dict
        Arguments of :class:`compensators.RunConfig` (``guard``, ``adapt``, ...).

    """

    label: str
    slug: str
    loop: dict
    run: dict


@dataclass(frozen=True)
class Scenario:
    """
    One named scenario: a loop and the variants it is run in.

    Attributes
    ----------
    name : str
    text : str
        One line on what it shows.
    loop : dict
        Arguments of :meth:`compensators.LoopConfig.make` every variant shares.
    variants : tuple of Variant
    cycles : float
    fine_steps : int
    kind : {'guard', 'drift', 'rths'}
        What its summary and figure tell: the guard's lead and fallback, a moving delay and
        the adaptations, or the RTHS criteria.

    """

    name: str
    text: str
    loop: dict
    variants: tuple
    cycles: float = 20.0
    fine_steps: int = 10
    kind: str = 'guard'

    def runs(self, clock='lockstep', time_scale=1.0):
        """Return the (label, RunConfig) pairs of the scenario."""
        return [(v.label, RunConfig(loop=LoopConfig.make(**dict(self.loop, **v.loop)),
                                    clock=clock, time_scale=time_scale, cycles=self.cycles,
                                    fine_steps=self.fine_steps, **v.run))
                for v in self.variants]


#: the drift scenario's plant: the pitch document with a disturbance input, a pitch moment
#: (rad/s^2) added to dQ/dt that the computer does not see
DRIFT_PLANT = dict(PITCH.doc, name='pitch-disturbed',
                   description=PITCH.doc['description'] + '; a pitch-moment disturbance g '
                   'enters dQ/dt (the computer does not measure it)',
                   excitation={'name': 'disturbance_moment', 'unit': 'rad/s^2',
                               'plant': [1, 0]})
#: and its drive: a sweep through the short-period mode (0.159 Hz at M_alpha = -1) that ends
#: at 55 s, as the delay nears two samples (the linear design matched to it crosses |z| = 1
#: at 56.55 s): the loop is then far from rest, and runs free
DRIFT_EXCITATION = 'chirp:f0=0.05,f1=0.3,duration=55,amp=0.5'


def _drift_variants():
    out = []
    for comp, mq in (('linear', -1.0), ('quadratic', -0.2)):
        for mode in ('none', 'match', 'model'):
            out.append(Variant(label=f'{comp} M_Q={mq:g}, adapt {mode}', slug=f'{comp}_{mode}',
                               loop={'plant_params': {'mq': mq, 'ma': -1.0},
                                     'compensator': comp},
                               run={'adapt': mode, 'guard': 'warn'}))
    return tuple(out)


#: the benchmark scenario's two excitations (ground acceleration, m/s^2)
RTHS_EXCITATIONS = (('chirp', 'chirp:f0=0.2,f1=8,duration=6,amp=1.5'),
                    ('ground motion', 'synthetic:seed=5,pga=0.3,duration=6'))
#: and its three compensators
RTHS_COMPENSATORS = ('delay', 'linear', 'ats')


def _rths_variants():
    return tuple(Variant(label=f'{exc}, {comp}', slug=f'{exc.split()[0]}_{comp}',
                         loop={'compensator': comp, 'excitation': spec}, run={})
                 for exc, spec in RTHS_EXCITATIONS for comp in RTHS_COMPENSATORS)


SCENARIOS = {
    'helicopter': Scenario(
        name='helicopter',
        text='quadratic prediction at 16 samples/cycle while the damping rises from hover '
             '(M_Q = -0.2) to top speed (M_Q = -1.0)',
        loop={'samples_per_cycle': 16.0, 'ma': -1.0, 'compensator': 'quadratic',
              'schedule': HELICOPTER},
        variants=tuple(Variant(label=label, slug=slug, loop={}, run={'guard': policy})
                       for label, slug, policy in (
                           ('no guard', 'plain', ''), ('guard: warn', 'warn', 'warn'),
                           ('guard: fallback:auto', 'fallback_auto', 'fallback:auto')))),
    'drift': Scenario(
        name='drift',
        text='tau/T rising from 1 to 2 at 20 samples/cycle: linear (M_Q = -1) and quadratic '
             '(M_Q = -0.2) prediction, designed once, matched to the delay, or chosen by the '
             'exact model',
        loop={'samples_per_cycle': 20.0, 'plant': DRIFT_PLANT, 'schedule': DRIFT,
              'excitation': DRIFT_EXCITATION},
        variants=_drift_variants(), cycles=16.0, kind='drift'),
    'rths-benchmark': Scenario(
        name='rths-benchmark',
        text='the virtual RTHS benchmark at 1024 Hz under a chirp and a synthetic ground '
             'motion: no compensation, linear prediction of the computation delay, ATS',
        loop={'plant': 'rths-benchmark', 'period': 1.0 / 1024, 'tau_over_t': 1.0},
        variants=_rths_variants(), cycles=25.0, fine_steps=2, kind='rths'),
}


#: lockstep runs of a scenario at once (at most the cores)
LOCKSTEP_JOBS = 2


def scenario_paths(name, out_dir):
    """Return the files a scenario writes: one recording per run, the figure, the JSON."""
    sc = SCENARIOS[name]
    recs = [os.path.join(out_dir, f'{name}_{v.slug}.mcap') for v in sc.variants]
    return recs, os.path.join(out_dir, f'{name}.png'), os.path.join(out_dir, f'{name}.json')


def _cycles(loop, t):
    return None if t is None else t * loop.wn / (2.0 * math.pi)


def run_scenario(name, out_dir, clock='lockstep', time_scale=1.0, force=False,
                 progress=None, stall_timeout=None):
    """
    Run a scenario's runs, analyse them, draw the figure; return the numbers (a dict).

    Lockstep runs are compared with the reference simulation given the same guard policy
    (``reference_max_relative``: the largest relative difference in the sampled alpha).
    """
    sc = SCENARIOS[name]
    recs, png, js = scenario_paths(name, out_dir)
    results = []
    kw = {} if stall_timeout is None else {'stall_timeout': stall_timeout}
    pairs = sc.runs(clock, time_scale)
    if clock == 'lockstep':
        # lockstep runs are exact under any load: two at a time, each on its own processes
        # (a run's analysis overlaps the next run), interrupted as a sweep is
        jobs = max(1, min(LOCKSTEP_JOBS, os.cpu_count() or 1, len(pairs)))
        status(f'{name}: {len(pairs)} runs, {jobs} at a time, lockstep')
        got, _ = run_points([run for _, run in pairs], recs, jobs=jobs,
                            progress=progress is not None, force=force,
                            stall_timeout=kw.get('stall_timeout', STALL_TIMEOUT),
                            reuse=False, label=name, detail=True, stop_on_error=True)
        failed = [(label, r) for (label, _), r in zip(pairs, got) if r and 'summary' not in r]
        if failed or None in got:          # the first failure stopped the runs not started
            label, r = failed[0] if failed else (None, {'error': 'not run'})
            raise ToolError(f'{name}: run {label!r}: {r["error"]}')
        for (label, run), r in zip(pairs, got):
            results.append((label, run, r['summary'], r['summary']['recording'],
                            r['analysis']))
    else:
        # wall-clock runs one at a time, nothing beside them: their timing is what they show
        for i, ((label, run), path) in enumerate(zip(pairs, recs)):
            if progress:
                progress(f'{name}: {label} ...')
            status(f'{name}: run {i + 1} of {len(pairs)} ({label}), {run.t_end:.4g} s of '
                   f'problem time, {run.clock}')
            s = run_loop(run, path, force=force, **kw)
            status(f'{name}: analysing run {i + 1} of {len(pairs)} ({label})')
            rec = read_recording(path)
            res = analyze(rec)
            results.append((label, run, s, rec, res))
    status(f'{name}: the summary and the figure')
    if sc.kind == 'drift':
        summary = _summarise_drift(sc, results)
        drift_figure(sc, results, png, [r['free'] for r in summary['runs']])
    elif sc.kind == 'rths':
        summary = _summarise_rths(sc, results)
        rths_figure(sc, results, png)
    else:
        summary = _summarise(sc, results)
        scenario_figure(sc, results, png)
    summary.update(figure=png, recordings=recs)
    write_text(js, json.dumps(summary, indent=1), force=force)
    summary['json'] = js
    return summary


def _summarise(sc, results):
    runs = []
    over_plain = None
    for label, run, s, rec, res in results:
        loop = run.loop
        g = res.get('guard') or {}
        over = s.get('overload_at')
        if not run.guard:
            over_plain = over
        item = {'label': label, 'policy': run.guard, 'outcome': s['outcome'],
                'file': s['file'], 'overload_t': over, 'overload_cycles': _cycles(loop, over),
                'first_warn_t': g.get('first_warn_t'), 'first_alarm_t': g.get('first_alarm_t'),
                'mq_at_warn': g.get('mq_at_warn'), 'mq_at_alarm': g.get('mq_at_alarm'),
                'fallback_t': g.get('fallback_t'), 'fallback_to': g.get('fallback_to'),
                'mq_at_fallback': g.get('mq_at_fallback'), 'verdict': res['verdict'],
                'error': res['error'], 'wall_seconds': s['wall_seconds']}
        if run.clock == 'lockstep':
            ref = _reference(run, rec)[1]
            item.update(reference_max_relative=ref['reference_max_relative'],
                        reference_switches=ref['reference_switches'])
        runs.append(item)
    loop = results[0][1].loop
    for item in runs:
        # how long before the overload (its own, or the unguarded run's) the guard spoke
        over = item['overload_t'] if item['overload_t'] is not None else over_plain
        for key in ('warn', 'alarm'):
            t = item[f'first_{key}_t']
            item[f'{key}_lead_cycles'] = (None if t is None or over is None else
                                          _cycles(loop, over - t))
    return {'scenario': sc.name, 'kind': sc.kind, 'text': sc.text,
            'config': results[0][1].to_dict(), 'runs': runs}


def _reference(run, rec):
    """Compare a lockstep recording with the reference (guard in the loop): a dict."""
    if run.guard:
        tr = simulate_guarded(run)[0]
    else:
        tr = simulate(run.loop, run.n_samples, overload=run.overload, adapt=run.adaptation)
    order = np.argsort(rec.output['j'], kind='stable')
    alpha = rec.output['alpha'][order]
    n = min(alpha.size, tr.alpha.size)
    scale = max(float(np.max(np.abs(tr.alpha[:n]))), 1e-300)
    out = {'reference_max_relative': float(np.max(np.abs(alpha[:n] - tr.alpha[:n])) / scale),
           'reference_switches': [list(x) for x in tr.switches]}
    if tr.advance is not None:
        adv = rec.output['advance'][order][:n]
        out['reference_advance_max_difference'] = float(np.max(np.abs(adv - tr.advance[:n])))
    return tr, out


def _summarise_drift(sc, results):
    runs = []
    for label, run, s, rec, res in results:
        ad = res.get('adapt') or {}
        g = res.get('guard') or {}
        e = res.get('error') or {}
        designs = ad.get('designs') or []
        said = [d['predicted_radius'] for d in designs if d['predicted_radius'] is not None]
        mq = (run.loop.mq if run.loop.is_pitch else
              float(run.loop.plant.params(run.loop.plant_params)['mq']))
        item = {'label': label, 'compensator': run.loop.compensator.spec, 'mq': mq,
                'adapt': run.adapt, 'outcome': s['outcome'], 'file': s['file'],
                'verdict': res['verdict'], 'wall_seconds': s['wall_seconds'],
                'designs': len(designs), 'advance_last': (designs[-1]['advance'] if designs
                                                          else None),
                'predicted_radius_max': max(said) if said else None,
                'radius_max': ad.get('radius_max'), 'min_margin': ad.get('min_margin'),
                'first_unstable_t': ad.get('first_unstable_t'),
                'first_alarm_t': g.get('first_alarm_t'),
                'estimate_error_max_over_t': ad.get('estimate_error_max_over_t'),
                'error_rms_alpha': e.get('rms_alpha'), 'error_max_alpha': e.get('max_alpha')}
        item['free'] = free_growth(rec)
        if run.clock == 'lockstep':
            item.update(_reference(run, rec)[1])
        runs.append(item)
    loop = results[0][1].loop
    return {'scenario': sc.name, 'kind': sc.kind, 'text': sc.text,
            'schedule': loop.schedule.text(),
            'excitation': None if loop.excitation is None else loop.excitation.spec,
            'runs': runs}


def free_growth(rec):
    """
    Identify the loop's largest mode from the free samples at the end of a recording.

    The free samples are :func:`~hybrid_tools.analysis.free_start`'s (after the excitation,
    the schedule's last breakpoint and the last re-design, less a few samples): there the
    loop is one fixed design running free, so its sampled signals are a sum of its modes.
    Returns a dict: ``t0``, ``t1`` (s), ``samples``, the identified largest ``radius``
    (matrix pencil over the states, ``m`` and ``y``, each scaled to its largest value) with
    its fit ``residual`` and ``order``, the exact model's largest |z| of the design in use
    there (``model_radius``: its largest over the samples), and ``growth`` (the largest
    |alpha| in the last natural period over that in the first); or with ``why`` instead
    when there are too few such samples or nothing to fit.
    """
    loop = rec.config.loop
    order = np.argsort(rec.output['j'], kind='stable')
    o = {k: v[order] for k, v in rec.output.items()}
    t = o['t_sample'].astype(float)
    if not t.size:
        return {'why': 'no samples'}
    k0, start = free_start(loop, o)
    per_cycle = max(2, int(round(loop.samples_per_cycle)))
    if t.size - k0 < 2 * per_cycle:
        return {'why': f'{max(t.size - k0, 0)} free samples after t = {start:.4g} s: fewer '
                       f'than two natural periods ({2 * per_cycle})'}
    names = [k for k in loop.model.states + ('m', 'y') if k in o]
    sig = scaled_channels(np.column_stack([o[k][k0:].astype(float) for k in names]))
    out = {'t0': float(t[k0]), 't1': float(t[-1]), 'samples': int(t.size - k0)}
    try:
        z, _ = identify_modes(sig, rel_tol=1e-9)
    except IdentificationError as e:
        out['why'] = f'nothing to identify: {e}'
        return out
    track = delay_track(rec, o)
    rad = track['radius'][k0:]
    rad = rad[np.isfinite(rad)]
    a = np.abs(o[loop.model.states[-1]][k0:].astype(float))
    first, last = float(np.max(a[:per_cycle])), float(np.max(a[-per_cycle:]))
    out.update(radius=float(np.max(np.abs(z))) if z.size else None, order=int(z.size),
               residual=fit_residual(sig, z),
               model_radius=float(np.max(rad)) if rad.size else None,
               growth=last / first if first > 0 else None, channel=loop.model.states[-1])
    return out


_CRITERIA_KEYS = ('J1', 'J2', 'J3', 'J4', 'J5', 'J6', 'J7', 'J8', 'J9')


def _summarise_rths(sc, results):
    runs = []
    for label, run, s, rec, res in results:
        cr = res.get('criteria') or {}
        item = {'label': label, 'compensator': run.loop.compensator.spec,
                'excitation': run.loop.excitation.spec, 'outcome': s['outcome'],
                'file': s['file'], 'verdict': res['verdict'],
                'wall_seconds': s['wall_seconds'],
                'criteria': {k: cr.get(k) for k in _CRITERIA_KEYS},
                'analytic_radius': res['analytic']['spectral_radius']}
        if run.clock == 'lockstep':
            tr = simulate(run.loop, rec.output['j'].size)
            order = np.argsort(rec.output['j'], kind='stable')
            got = rec.output['xe'][order]
            scale = max(float(np.max(np.abs(tr.x[:, 0]))), 1e-300)
            item['reference_max_relative'] = float(np.max(np.abs(got - tr.x[:, 0])) / scale)
        runs.append(item)
    return {'scenario': sc.name, 'kind': sc.kind, 'text': sc.text, 'runs': runs}


def rths_table(summary):
    """Return the benchmark scenario's criteria side by side (Markdown)."""
    keys = _CRITERIA_KEYS
    lines = ['| run | ' + ' | '.join(keys) + ' | verdict |',
             '|---|' + '---:|' * len(keys) + '---|']
    for r in summary['runs']:
        vals = ['-' if r['criteria'][k] is None else f'{r["criteria"][k]:.3g}' for k in keys]
        lines.append(f'| {r["label"]} | ' + ' | '.join(vals) + f' | {r["verdict"]} |')
    return '\n'.join(lines)
