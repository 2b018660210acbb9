"""The tests' compensator tables (``tests/support/cases.py``) cover every kind the core has."""

from cases import specs, TABLES
from compensators.compensator import KINDS, parse_compensator
import pytest


@pytest.mark.parametrize('name', sorted(TABLES))
def test_each_table_covers_every_kind(name):
    kinds = {parse_compensator(s).kind for s in specs(TABLES[name])}
    assert kinds == set(KINDS), f'{name} misses {sorted(set(KINDS) - kinds)}'


def test_a_table_without_a_kind_is_found():
    short = [s for s in specs(TABLES['LOCKSTEP']) if not s.startswith('foh')]
    assert {parse_compensator(s).kind for s in short} != set(KINDS)
