"""
Golden numbers of the pitch loop, computed before the plant was generalised.

``values()`` returns, for every compensator kind, several delays and a schedule, the loop
matrix, a reference trajectory and the ideal solution as arrays.  ``data/pitch_golden.json``
holds them as numbers: they were computed by this module with the code of commit ``bf5d7aa``
(the last one with the pitch loop only) checked out, ``PYTHONPATH=<that checkout>/hybrid_ws/
src/compensators python tests/golden_pitch.py``.  ``test_plants.py`` compares today's pitch
preset with them within :data:`RTOL` of each array's largest magnitude.

Why numbers and a tolerance, not hashes of the bytes: the same code gives different last bits
on different CPUs (BLAS/LAPACK kernels, numpy's SIMD loops).  Frozen sha256 digests of these
arrays, written on one machine, failed for 5 of the 16 cases on an AMD EPYC, for the old code
itself as much as for the new one.
"""

import json
import pathlib
import sys

import numpy as np

GOLDEN = pathlib.Path(__file__).with_name('data') / 'pitch_golden.json'
#: relative tolerance (of an array's largest magnitude): far above the last-bit differences
#: between machines (about 1e-15, grown by at most a few orders over 90 cycles of a loop that
#: may be unstable), far below any change of the model (a changed gain, delay or step moves
#: these arrays by 1e-4 or more)
RTOL = 1e-9

CASES = (
    ('delay', 1.0, -0.5, None), ('linear', 1.0, -1.0, None), ('quadratic', 0.6, -0.2, None),
    ('munroe:taps=4,degree=2', 2.3, -1.5, None), ('coeffs:1.7,-0.4,-0.3', 0.0, -0.8, None),
    ('miura-iwata', 1.0, -0.5, None), ('miura-iwata:lead=0.8', 0.4, -1.2, None),
    ('foh', 1.0, -0.5, None), ('foh', 1.7, -1.0, None), ('input', 1.0, -0.5, None),
    ('input:lead=2', 2.5, -0.3, None), ('corrected', 1.0, -0.5, None),
    ('corrected:mq=-0.3,ma=-0.8', 0.5, -0.5, None), ('ideal', 0.0, -0.5, None),
    ('linear', 1.0, -1.0, 'mq=0:-1,30:-0.2'), ('corrected', 1.0, -1.0, 'mq=0:-1,20:-0.4'),
)


def key(comp, r, mq, sched):
    """Return the name of one case."""
    return f'{comp} tau/T={r} mq={mq} schedule={sched}'


def values():
    """Return {case: {'matrix', 'trajectory', 'ideal'}} as float arrays."""
    from compensators.loopconfig import LoopConfig
    from compensators.loop import loop_matrix
    from compensators.sim import ideal_solution, simulate
    out = {}
    for comp, r, mq, sched in CASES:
        cfg = LoopConfig.make(mq=mq, ma=-1.0, samples_per_cycle=12.0, tau_over_t=r,
                              compensator=comp, q0=0.25, alpha0=1.0, schedule=sched)
        tr = simulate(cfg, 90)
        t = np.linspace(0.0, 40.0, 57)
        out[key(comp, r, mq, sched)] = {
            'matrix': np.asarray(loop_matrix(cfg.at(0.0)), dtype=float),
            'trajectory': np.c_[tr.t, tr.q, tr.alpha, tr.m, tr.y].astype(float),
            'ideal': np.asarray(ideal_solution(cfg, t), dtype=float)}
    return out


def load():
    """Return the stored golden values as {case: {name: array}}."""
    data = json.loads(GOLDEN.read_text())
    return {case: {name: np.asarray(v, dtype=float) for name, v in arrays.items()}
            for case, arrays in data['cases'].items()}


if __name__ == '__main__':
    doc = {'provenance': 'tests/golden_pitch.py run with the compensators package of commit '
                         'bf5d7aa (the pitch loop before any other plant existed)',
           'cases': {case: {name: a.tolist() for name, a in arrays.items()}
                     for case, arrays in values().items()}}
    # one line per array: readable diffs, repr floats (they read back to the same doubles)
    lines = ['{"provenance": ' + json.dumps(doc['provenance']) + ',', ' "cases": {']
    cases = sorted(doc['cases'].items())
    for i, (case, arrays) in enumerate(cases):
        lines.append(f'  {json.dumps(case)}: {{')
        items = sorted(arrays.items())
        for j, (name, a) in enumerate(items):
            comma = ',' if j < len(items) - 1 else ''
            lines.append(f'   {json.dumps(name)}: {json.dumps(a)}{comma}')
        lines.append('  }' + (',' if i < len(cases) - 1 else ''))
    lines.append(' }}')
    GOLDEN.write_text('\n'.join(lines) + '\n')
    sys.exit(0)
