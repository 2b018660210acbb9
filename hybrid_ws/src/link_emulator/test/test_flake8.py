"""This package against ROS 2's flake8 configuration (ament_flake8)."""

import os

from ament_flake8.main import main_with_errors
import pytest

PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    monkeypatch.chdir(PACKAGE_DIR)
    rc, errors = main_with_errors(argv=[])
    assert rc == 0, f'{len(errors)} flake8 findings in {PACKAGE_DIR}:\n' + '\n'.join(errors)
