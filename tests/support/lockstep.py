"""The check every lockstep run's test makes: its samples are the reference simulation's."""

import numpy as np

__all__ = ['assert_equals_reference']


def assert_equals_reference(output, loop, rel=1e-9):
    """
    Assert a recording's outputs equal ``simulate(loop, n)`` column by column; return it.

    Each plant state, m and y must agree within ``rel`` of the reference column's largest
    magnitude (the nodes and the reference compose the same objects; only the transport
    differs).
    """
    from compensators.sim import simulate
    ref = simulate(loop, output['j'].size)
    cols = [output[k] for k in loop.model.states] + [output['m'], output['y']]
    for name, ours, theirs in zip(list(loop.model.states) + ['m', 'y'], cols,
                                  list(ref.x.T) + [ref.m, ref.y]):
        err = np.max(np.abs(ours - theirs))
        assert err <= rel * np.max(np.abs(theirs)), (name, err)
    return ref
