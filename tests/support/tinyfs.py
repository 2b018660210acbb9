"""A small file system of a test's own, to fill: a tmpfs mounted in its folder (root only)."""

import contextlib
import subprocess

import pytest


@contextlib.contextmanager
def tiny_filesystem(folder, size='256k'):
    """Mount a tmpfs of ``size`` at ``folder`` (made); skip the test where that cannot be."""
    folder.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(folder)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
    try:
        yield folder
    finally:
        subprocess.run(['umount', '-l', str(folder)], capture_output=True)
