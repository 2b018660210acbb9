"""``compensators.search.bisect`` against a known crossing and scipy's bisection."""

import math

from compensators.search import bisect
import pytest
from scipy.optimize import bisect as scipy_bisect


@pytest.mark.parametrize('before,after', [(1.0, 2.0), (2.0, 1.0)])
def test_the_bracket_closes_on_the_crossing_from_either_side(before, after):
    crossed = (lambda x: x * x > 2.0) if after > before else (lambda x: x * x < 2.0)
    b, a = bisect(crossed, before, after, tol=1e-12)
    assert abs(a - b) <= 1e-12
    assert not crossed(b) and crossed(a)
    assert 0.5 * (a + b) == pytest.approx(math.sqrt(2.0), abs=1e-12)


def test_steps_halve_exactly_that_many_times():
    b, a = bisect(lambda x: x > 0.3, 0.0, 1.0, steps=10)
    assert a - b == pytest.approx(2.0 ** -10, rel=1e-15)


def test_it_agrees_with_scipy():
    f = lambda x: math.cos(x) - x                                     # noqa: E731
    b, a = bisect(lambda x: f(x) < 0.0, 0.0, 1.0, tol=1e-13)
    assert 0.5 * (a + b) == pytest.approx(scipy_bisect(f, 0.0, 1.0, xtol=1e-13), abs=2e-13)


def test_one_stopping_rule_only():
    with pytest.raises(ValueError):
        bisect(lambda x: x > 0.5, 0.0, 1.0)
    with pytest.raises(ValueError):
        bisect(lambda x: x > 0.5, 0.0, 1.0, tol=0.1, steps=3)
