"""Validators for the files a command writes: one line and exit status 2 before anything runs."""

import os

from hybrid_common.files import OutputError, check_output, probe_writable

from .errors import UsageError

__all__ = ['check_png', 'check_recording_out', 'check_out_dir']


def check_png(path, option):
    """A PNG path whose directory exists and is writable."""
    if not path.lower().endswith('.png'):
        raise UsageError(f'{option} must name a .png file, got {path!r}')
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UsageError(f'{option} directory does not exist: {d}')
    try:
        probe_writable(d)
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None


def check_out_dir(path, option):
    """A directory that exists or can be made, and can be written in."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f'{option} {path} exists and is not a directory')
    try:
        os.makedirs(path, exist_ok=True)
        probe_writable(path)
    except OSError as e:
        raise UsageError(f'{option} {path} cannot be created: {e.strerror}') from None
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None


def check_recording_out(path, suffix='.mcap', force=False, option='--out'):
    """A recording path that can be written and would replace no recording (unless force)."""
    if not path.endswith(suffix):
        raise UsageError(f'{option} must name a {suffix} file, got {path!r}')
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        try:
            os.makedirs(d, exist_ok=True)
        except OSError as e:
            raise UsageError(f'{option} directory {d} cannot be created: {e.strerror}') from None
    try:
        check_output(path, force)
    except OutputError as e:
        raise UsageError(f'{option}: {e}') from None
