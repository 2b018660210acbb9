"""
The sampled loop as discrete state space with dt = T, for python-control or any other tool.

:func:`export_loop` gives plain data: the closed loop ``s_{j+1} = A s_j + B w_j``,
``out_j = C s_j`` (the loop matrix of :mod:`compensators.loop`; ``out`` the sampled states as
reported, m and y; ``w`` a disturbance added to the held input over each period, through the
same exact integration) and its open-loop pieces (the plant under a zero-order hold, the
law's gains, the output filter's taps, the delay).  :func:`python_control_source` writes
that as a Python module that builds ``control.ss`` objects.

An excited loop has a second input, the excitation g_j = g(jT): the exact model
``s_{j+1} = A s_j + N0 g_j + N1 g_{j+1}`` in standard form, on the state ``s_j - N1 g_j``
(input matrix ``A N1 + N0``, feed-through ``C N1`` plus m's and y's direct terms), so that
``control.forced_response(closed_loop, T, U=[w, g], X0=x0 - N1 g_0)`` gives the excited
reference simulation's samples (``x0_excited`` is that initial state for g_0 = 0).
"""

import json

import numpy as np

from .loop import law_gains, loop_model, measurement, plant_ab, segment_maps

__all__ = ['export_loop', 'python_control_source']


def _names(loop, lm):
    model = loop.model
    names = list(model.states) + [f'w{i}' for i in range(lm.nw)]
    names += [f'y[j-{i}]' for i in range(1, lm.ny + 1)]
    names += [f'm[j-{i}]' for i in range(1, lm.nm + 1)]
    return names


def export_loop(loop):
    """Return the loop as discrete state-space data (JSON-ready dict)."""
    t = np.array([loop.period])
    lm = loop_model(loop, t)
    a, b = plant_ab(loop, t)
    e, f0, _ = segment_maps(a, b, t)
    n, size = lm.n, lm.size
    b_cl = np.zeros((size, 1))
    b_cl[:n, 0] = f0[0]
    c_cl = np.vstack([lm.meas_rows[0], lm.m_row[0][None, :], lm.y_row[0][None, :]])
    d_cl = np.zeros((c_cl.shape[0], 1))
    inputs = ['disturbance on the held input']
    excited = {}
    if lm.excited:
        n0, n1 = lm.exc0[0], lm.exc1[0]
        direct = np.r_[np.zeros(n), lm.m_exc[0], lm.y_exc[0]]
        b_cl = np.c_[b_cl, lm.matrix[0] @ n1 + n0]
        d_cl = np.c_[d_cl, c_cl @ n1 + direct]
        name, unit = loop.model.excitation
        inputs.append(f'excitation {name} ({unit or "no unit"}) at the sample instants')
        excited = {'N0': n0.tolist(), 'N1': n1.tolist(), 'state_shift': 'state = s_j - N1 g_j'}
    cm, dm = measurement(loop, t)
    model = loop.model
    out = {
        'format': 'hybrid-loop-state-space/1',
        'dt': loop.period,
        'config': loop.to_dict(),
        'closed_loop': {
            'A': lm.matrix[0].tolist(), 'B': b_cl.tolist(), 'C': c_cl.tolist(),
            'D': d_cl.tolist(), 'x0': lm.initial_state(loop).tolist(),
            'states': _names(loop, lm), 'inputs': inputs,
            'outputs': list(model.states) + ['m', 'y'], **excited,
        },
        'plant_zoh': {
            'A': e[0].tolist(), 'B': f0[0].reshape(-1, 1).tolist(), 'C': cm[0].tolist(),
            'D': dm[0].reshape(-1, 1).tolist(), 'states': list(model.states),
            'inputs': [model.input], 'outputs': list(model.outputs),
            'note': 'the analog side over one period under a zero-order hold (the '
                    "compensator's plant-side changes included); D applies to the input "
                    'held before the sample',
        },
        'law': {'K': law_gains(loop).tolist(), 'A': model.law_a.tolist(),
                'B': model.law_b.tolist(), 'C': model.law_c.tolist()},
        'filter': [float(v) for v in loop.coeffs],
        'tau_over_t': loop.tau_over_t,
    }
    return out


def _arr(v):
    return 'np.array(' + json.dumps(v) + ', dtype=float)'


def python_control_source(data):
    """Python source that builds the exported loop as ``control.ss`` objects."""
    cl, pz = data['closed_loop'], data['plant_zoh']
    return f'''"""
Sampled hybrid loop exported by `hybrid export` (dt = T = {data['dt']!r} s).

closed_loop: s[j+1] = A s[j] + B w[j], out[j] = C s[j]; states {cl['states']};
outputs {cl['outputs']}; w is a disturbance added to the held input over a period.
x0 is the loop's initial state; control.initial_response(closed_loop, T=..., X0=x0) gives
the reference simulation's samples.  plant_zoh is the analog side under a zero-order hold.
Run configuration: {json.dumps(data['config'], sort_keys=True)[:2000]}
"""

import control
import numpy as np

dt = {data['dt']!r}
A = {_arr(cl['A'])}
B = {_arr(cl['B'])}
C = {_arr(cl['C'])}
D = {_arr(cl['D'])}
x0 = {_arr(cl['x0'])}
# inputs: {cl['inputs']}
N1 = {_arr(cl.get('N1', [0.0] * len(cl['x0'])))}
closed_loop = control.ss(A, B, C, D, dt, states={json.dumps(cl['states'])},
                         outputs={json.dumps(cl['outputs'])})
plant_zoh = control.ss({_arr(pz['A'])}, {_arr(pz['B'])}, {_arr(pz['C'])}, {_arr(pz['D'])}, dt)
law_gains = {_arr(data['law']['K'])}
filter_taps = {_arr(data['filter'])}
tau_over_t = {data['tau_over_t']!r}
'''
