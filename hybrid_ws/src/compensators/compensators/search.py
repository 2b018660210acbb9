"""
Bisection: the one way the core narrows a crossing (a stability limit, a band's edge, a margin).

The model's verdicts are exact at each point, so the crossing is bracketed by a point where a
predicate holds and one where it does not, and halved until the bracket is narrow enough.
"""

__all__ = ['bisect']


def bisect(crossed, before, after, tol=None, steps=None):
    """
    Narrow the bracket ``(before, after)`` of the point where ``crossed(x)`` becomes true.

    Parameters
    ----------
    crossed : callable
        ``crossed(x) -> bool``; false at ``before``, true at ``after`` (not re-checked).
    before, after : float
        The bracket; either may be the larger.
    tol : float, optional
        Stop once ``abs(after - before) <= tol``.
    steps : int, optional
        Halve exactly this many times (instead of ``tol``).

    Returns
    -------
    (float, float)
        The narrowed ``(before, after)``: ``crossed`` is false at the first, true at the second;
        the crossing is between them (callers take the midpoint or the side they need).

    """
    if (tol is None) == (steps is None):
        raise ValueError('give exactly one of tol or steps')
    if steps is not None:
        for _ in range(int(steps)):
            before, after = _halve(crossed, before, after)
        return before, after
    while abs(after - before) > tol:
        before, after = _halve(crossed, before, after)
    return before, after


def _halve(crossed, before, after):
    mid = 0.5 * (before + after)
    return (before, mid) if crossed(mid) else (mid, after)
