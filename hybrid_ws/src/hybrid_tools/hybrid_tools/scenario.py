"""
Named scenarios: a set of distributed runs told as one story, with one figure and numbers.

``helicopter`` is the paper's own: quadratic prediction at 16 samples per cycle is fine at
hover (light damping, M_Q = -0.2) and oscillates at top speed (M_Q = -1.0).  The damping rises
along a schedule, and the same loop runs three times: without the guard (it overloads), with
the guard's ``warn`` policy (how long before the overload it warned, in cycles) and with
``fallback:auto`` (the compensator it chose, when, and the error against the ideal solution).
Each run is also checked against the reference simulation with the guard in the loop
(:func:`compensators.guard.simulate_guarded`) when it is a lockstep run.
"""

from dataclasses import dataclass
import json
import math
import os

from compensators import LoopConfig, RunConfig
from compensators.guard import simulate_guarded
from compensators.schedule import HELICOPTER
from compensators.sim import simulate
from hybrid_common.files import write_text
import numpy as np

from .analysis import analyze
from .figures import scenario_figure
from .launch import run_loop
from .recording import read_recording

__all__ = ['Scenario', 'SCENARIOS', 'run_scenario', 'scenario_paths']


@dataclass(frozen=True)
class Scenario:
    """
    One named scenario: a loop and the guard policies it is run with.

    Attributes
    ----------
    name : str
    text : str
        One line on what it shows.
    loop : dict
        Arguments of :meth:`compensators.LoopConfig.make`.
    policies : tuple of (str, str)
        (label, guard policy) per run; '' runs no guard.
    cycles : float
    fine_steps : int

    """

    name: str
    text: str
    loop: dict
    policies: tuple
    cycles: float = 20.0
    fine_steps: int = 10

    def runs(self, clock='lockstep', time_scale=1.0):
        """Return the (label, RunConfig) pairs of the scenario."""
        loop = LoopConfig.make(**self.loop)
        return [(label, RunConfig(loop=loop, clock=clock, time_scale=time_scale,
                                  cycles=self.cycles, fine_steps=self.fine_steps, guard=policy))
                for label, policy in self.policies]


SCENARIOS = {
    'helicopter': Scenario(
        name='helicopter',
        text='quadratic prediction at 16 samples/cycle while the damping rises from hover '
             '(M_Q = -0.2) to top speed (M_Q = -1.0)',
        loop={'samples_per_cycle': 16.0, 'ma': -1.0, 'compensator': 'quadratic',
              'schedule': HELICOPTER},
        policies=(('no guard', ''), ('guard: warn', 'warn'),
                  ('guard: fallback:auto', 'fallback:auto'))),
}


def scenario_paths(name, out_dir):
    """Return the files a scenario writes: one recording per run, the figure, the JSON."""
    sc = SCENARIOS[name]
    recs = [os.path.join(out_dir, f'{name}_{_slug(p) or "plain"}.mcap') for _, p in sc.policies]
    return recs, os.path.join(out_dir, f'{name}.png'), os.path.join(out_dir, f'{name}.json')


def _slug(policy):
    return policy.replace('fallback:', 'fallback_').replace(':', '_')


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
    for (label, run), path in zip(sc.runs(clock, time_scale), recs):
        if progress:
            progress(f'{name}: {label} ...')
        s = run_loop(run, path, force=force, **kw)
        rec = read_recording(path)
        res = analyze(rec)
        results.append((label, run, s, rec, res))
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
            tr = (simulate_guarded(run)[0] if run.guard else
                  simulate(loop, run.n_samples, overload=run.overload))
            alpha = rec.output['alpha'][np.argsort(rec.output['j'], kind='stable')]
            n = min(alpha.size, tr.alpha.size)
            scale = max(float(np.max(np.abs(tr.alpha[:n]))), 1e-300)
            item['reference_max_relative'] = float(np.max(np.abs(alpha[:n] - tr.alpha[:n])) /
                                                   scale)
            item['reference_switches'] = [list(x) for x in tr.switches]
        runs.append(item)
    loop = results[0][1].loop
    for item in runs:
        # how long before the overload (its own, or the unguarded run's) the guard spoke
        over = item['overload_t'] if item['overload_t'] is not None else over_plain
        for key in ('warn', 'alarm'):
            t = item[f'first_{key}_t']
            item[f'{key}_lead_cycles'] = (None if t is None or over is None else
                                          _cycles(loop, over - t))
    return {'scenario': sc.name, 'text': sc.text, 'config': results[0][1].to_dict(),
            'runs': runs}
