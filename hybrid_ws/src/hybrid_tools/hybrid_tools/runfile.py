"""
Run files: a run's options in YAML (``hybrid run --config RUN.yaml``).

A run file is a mapping whose keys are the long options of ``hybrid run`` and ``hybrid
sweep`` without the dashes, ``-`` or ``_`` alike (``samples_per_cycle: 16``, ``guard:
fallback:auto``).  The schedule may be given as text or as a mapping of gains to [t, value]
pairs::

    samples_per_cycle: 16
    compensator: quadratic
    schedule:
      mq: [[0, -0.2], [40, -0.2], [80, -1.0]]
    guard: fallback:auto

Another plant: ``plant: two-storey`` (or a plant file's path) and its parameters as a mapping,
``set: {k2: 2.0e7}``.  The file's options are placed before those on the command line, so an
option given there wins; everything is then checked exactly as if typed (same messages, exit
2).
"""

import math

from .errors import UsageError
from .yamlfile import load_yaml, YamlRefused

__all__ = ['expand_config', 'FILE_OPTIONS', 'load_run_file']

#: keys a run file may hold (the long options of run and sweep that describe a run)
FILE_OPTIONS = ('plant', 'set', 'mq', 'ma', 'samples-per-cycle', 'period', 'tau-over-t',
                'compensator', 'alpha0', 'q0', 'schedule', 'cycles', 'problem-time', 'clock',
                'time-scale', 'fine-steps', 'overload', 'stall-timeout', 'guard', 'hosts', 'link',
                'loop-reader', 'excite', 'rig')
#: commands that take ``--config`` (every command with the run options)
COMMANDS = ('run', 'sweep', 'ensemble', 'params')
#: options of which one is given at most, and the short forms typed for them: an option typed
#: on the command line replaces the file's choice from its group, so the command line wins
EXCLUSIVE = ((('samples-per-cycle', '-N'), ('period', '-T')),
             (('cycles',), ('problem-time',)))
#: a run file larger than this is not a run file
MAX_BYTES = 1 << 20


def _scalar(path, key, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise UsageError(f'{path}: {key} must be a number or text, got {v!r}')
    if isinstance(v, float) and not math.isfinite(v):
        raise UsageError(f'{path}: {key} must be finite, got {v!r}')
    return v if isinstance(v, str) else repr(v)


def _schedule(path, v):
    if isinstance(v, str):
        return v
    if not isinstance(v, dict):
        raise UsageError(f'{path}: schedule must be text or a mapping of gains to [t, value] '
                         'pairs')
    parts = []
    for gain, pts in v.items():
        if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) == 2
                                                for p in pts):
            raise UsageError(f'{path}: schedule {gain}: expected a list of [t, value] pairs')
        parts.append(f'{gain}=' + ','.join(f'{_scalar(path, "schedule", t)}:'
                                           f'{_scalar(path, "schedule", x)}' for t, x in pts))
    return ';'.join(parts)


def load_run_file(path):
    """Read a run file; return the options it gives as command-line words."""
    try:
        with open(path, 'rb') as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as e:
        raise UsageError(f'--config {path}: {e.strerror or e}') from None
    if len(raw) > MAX_BYTES:
        raise UsageError(f'--config {path}: larger than {MAX_BYTES} bytes; not a run file')
    try:
        data = load_yaml(raw.decode('utf-8'))
    except UnicodeDecodeError:
        raise UsageError(f'--config {path}: not a text file') from None
    except YamlRefused as e:
        raise UsageError(f'--config {path}: not a run file: {e}') from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UsageError(f'--config {path}: expected a mapping of options, got '
                         f'{type(data).__name__}')
    words, given = [], {}
    for key, v in data.items():
        opt = str(key).replace('_', '-')
        if opt not in FILE_OPTIONS:
            raise UsageError(f'--config {path}: unknown key {key!r} (allowed: '
                             f'{", ".join(FILE_OPTIONS)})')
        if opt in given:
            raise UsageError(f'--config {path}: {given[opt]!r} and {key!r} are the same '
                             'option; give it once')
        given[opt] = key
        if opt == 'set':
            if not isinstance(v, dict):
                raise UsageError(f'{path}: set must be a mapping of plant parameters to values')
            words += [f'--set={k}={_scalar(path, "set", x)}' for k, x in v.items()]
            continue
        text = _schedule(path, v) if opt == 'schedule' else _scalar(path, key, v)
        words.append(f'--{opt}={text}')
    return words


def expand_config(argv):
    """
    Replace ``--config FILE`` in a run or sweep command line by the file's options.

    They go right after the command name, so options typed after them win.
    """
    argv = list(argv)
    if not argv or argv[0] not in COMMANDS:
        return argv
    out, files, i = [argv[0]], [], 1
    while i < len(argv):
        a = argv[i]
        if a == '--':
            out.extend(argv[i:])
            break
        if a == '--config':
            if i + 1 >= len(argv):
                raise UsageError('--config needs a file, e.g. --config run.yaml')
            files.append(argv[i + 1])
            i += 2
            continue
        if a.startswith('--config='):
            files.append(a.split('=', 1)[1])
        else:
            out.append(a)
        i += 1
    if len(files) > 1:
        raise UsageError('give --config once')
    if files:
        words = load_run_file(files[0])
        typed = out[1:]
        for group in EXCLUSIVE:
            for member in group:
                if any(_names(w, member) for w in typed):
                    others = [m for m in group if m is not member]
                    words = [w for w in words if not any(_names(w, m) for m in others)]
        out[1:1] = words
    return out


def _names(word, member):
    """Tell whether the command-line word ``word`` gives the option ``member`` names."""
    long, short = '--' + member[0], member[1] if len(member) > 1 else None
    if word == long or word.startswith(long + '='):
        return True
    return short is not None and (word == short or (word.startswith(short) and
                                                    not word.startswith('--')))
