"""
The RTHS benchmark's criteria J1-J9 of a recorded run (``criteria`` of ``analyze --json``).

For an excited run of a plant with a ``reference`` (the ``rths-benchmark`` preset): the
actuator's target is the recorded m, the measured displacement the plant's first output at
the samples, the hybrid storeys beyond the first the law's own states, recomputed from the
recorded samples with the configured law (the computer's code), and the reference the
all-numerical structure under the same excitation (:mod:`compensators.criteria`).
"""

from compensators.criteria import CRITERIA, CriteriaError, loop_criteria
from compensators.sim import DigitalComputer
import numpy as np

__all__ = ['criteria_block']


def criteria_block(rec, o):
    """
    Return the criteria of the samples ``o`` (sorted by j, one clean stretch), or None.

    None when the loop is not excited or its plant has no reference; a dict with ``error``
    when the run cannot be scored.
    """
    run = rec.config
    loop = run.loop
    if not loop.excited or loop.model.reference is None or o['j'].size == 0:
        return None
    comp = DigitalComputer(loop, run.compensators, run.adaptation)
    states = np.c_[tuple(o[k] for k in loop.model.states)]
    ws = []
    for x, u, t, law, adv, jj in zip(states, o['u_now'], o['t_sample'],
                                     o['compensator'].astype(int), o['advance'],
                                     o['j'].astype(int)):
        comp.switch(law)
        if run.adaptation.active and law == 0 and adv != comp.advance:
            comp.use_design(adv)
        ws.append(comp.w.copy())
        comp.compute(x, u, t, int(jj))
    try:
        out = loop_criteria(loop, o['t_sample'], states, o['m'], np.array(ws))
    except CriteriaError as e:
        return {'error': str(e)}
    out['definitions'] = dict(CRITERIA)
    out['samples'] = int(o['j'].size)
    return out
