"""
Fingerprints of the pitch loop's numbers, frozen before the plant was generalised.

``fingerprints()`` hashes the exact bytes of loop matrices, reference trajectories and ideal
solutions for every compensator kind, several delays and a schedule.  The file
``data/pitch_golden.json`` was written by this module (``python tests/golden_pitch.py``) at the
commit before any plant other than the pitch loop existed; ``test_plants.py`` checks that the
general code still gives those bytes (the pitch preset is bit-for-bit the old loop).
"""

import hashlib
import json
import pathlib
import sys

import numpy as np

GOLDEN = pathlib.Path(__file__).with_name('data') / 'pitch_golden.json'

CASES = (
    ('delay', 1.0, -0.5, None), ('linear', 1.0, -1.0, None), ('quadratic', 0.6, -0.2, None),
    ('munroe:taps=4,degree=2', 2.3, -1.5, None), ('coeffs:1.7,-0.4,-0.3', 0.0, -0.8, None),
    ('miura-iwata', 1.0, -0.5, None), ('miura-iwata:lead=0.8', 0.4, -1.2, None),
    ('foh', 1.0, -0.5, None), ('foh', 1.7, -1.0, None), ('input', 1.0, -0.5, None),
    ('input:lead=2', 2.5, -0.3, None), ('corrected', 1.0, -0.5, None),
    ('corrected:mq=-0.3,ma=-0.8', 0.5, -0.5, None), ('ideal', 0.0, -0.5, None),
    ('linear', 1.0, -1.0, 'mq=0:-1,30:-0.2'), ('corrected', 1.0, -1.0, 'mq=0:-1,20:-0.4'),
)


def _h(a):
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()).hexdigest()


def fingerprints():
    """Return {case: {matrix, trajectory, ideal}} as hex digests."""
    from compensators.config import LoopConfig
    from compensators.loop import loop_matrix
    from compensators.sim import ideal_solution, simulate
    out = {}
    for comp, r, mq, sched in CASES:
        cfg = LoopConfig.make(mq=mq, ma=-1.0, samples_per_cycle=12.0, tau_over_t=r,
                              compensator=comp, q0=0.25, alpha0=1.0, schedule=sched)
        tr = simulate(cfg, 90)
        t = np.linspace(0.0, 40.0, 57)
        key = f'{comp} tau/T={r} mq={mq} schedule={sched}'
        out[key] = {'matrix': _h(loop_matrix(cfg.at(0.0))),
                    'trajectory': _h(np.c_[tr.t, tr.q, tr.alpha, tr.m, tr.y]),
                    'ideal': _h(ideal_solution(cfg, t))}
    return out


if __name__ == '__main__':
    GOLDEN.write_text(json.dumps(fingerprints(), indent=1, sort_keys=True) + '\n')
    sys.exit(0)
