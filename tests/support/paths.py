"""Where the repository and the tests live, for tests in any folder under ``tests/``."""

import pathlib

#: the tests' folder
TESTS = pathlib.Path(__file__).resolve().parent.parent
#: the repository's root
REPO = str(TESTS.parent)
