"""
The tests and scripts against the same linters as the packages (ament's configuration).

The packages check themselves (each has ``test/test_flake8.py`` and ``test/test_pep257.py``);
this covers what lives outside them.
"""

import glob
import os

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
from paths import REPO as ROOT
import pytest

PATHS = ['tests'] + sorted(os.path.relpath(p, ROOT)
                           for p in glob.glob(os.path.join(ROOT, 'scripts', '*.py')))


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8_tests_and_scripts(monkeypatch):
    monkeypatch.chdir(ROOT)
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, f'{len(errors)} flake8 findings:\n' + '\n'.join(errors)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257_tests_and_scripts(monkeypatch):
    monkeypatch.chdir(ROOT)
    assert pep257_main(argv=PATHS) == 0, 'docstring findings (listed above)'
