"""This package's docstrings against ament_pep257's convention."""

import os

from ament_pep257.main import main
import pytest

PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    monkeypatch.chdir(PACKAGE_DIR)
    assert main(argv=['.', 'test']) == 0, 'docstring findings (listed above)'
