"""
Run files: a run's options in YAML (``hybrid run --config RUN.yaml``).

A run file is a mapping whose keys are the long options of its command (``run``, ``sweep``,
``ensemble``, ``params``: every command the parser gives ``--config``) without the dashes, ``-``
or ``_`` alike (``samples_per_cycle: 16``, ``guard: fallback:auto``), read from the parser
itself, so every option is a key.  Each value is of its option's own kind: a number for a
number, a whole number for an integer, true or false for a switch, text for text; the
schedule may be given as text or as a mapping of gains to [t, value] pairs of numbers::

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

import argparse
import math
import os
import re
import stat

from compensators.schedule import QUANTITIES

from .errors import UsageError
from .yamlfile import load_yaml, YamlRefused

__all__ = ['config_commands', 'expand_config', 'file_options', 'load_run_file']

#: a run file larger than this is not a run file
MAX_BYTES = 1 << 20
#: a plant parameter's name in ``set:`` (what ``--set NAME=VALUE`` takes as NAME)
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


def _commands(parser):
    """Return {command name: its parser} of the ``hybrid`` parser ``parser``."""
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def config_commands(parser):
    """Return the names of the commands of ``parser`` that take ``--config RUN.yaml``."""
    return tuple(name for name, sub in _commands(parser).items()
                 if '--config' in sub._option_string_actions)


def file_options(parser, command):
    """
    Return {key: argparse action} of what a run file of ``command`` may give.

    The keys are the command's long options without the dashes (every one but ``--config``
    and ``--help``), read from the parser itself, so a new option is a key at once.
    """
    out = {}
    for a in _commands(parser)[command]._actions:
        longs = [o for o in a.option_strings if o.startswith('--')]
        if longs and not isinstance(a, argparse._HelpAction) and longs[0] != '--config':
            out[longs[0][2:]] = a
    return out


def _kind(action):
    """Return the kind of YAML value an option takes: flag, int, number or text."""
    if action.nargs == 0:
        return 'flag'
    if action.type is int:
        return 'int'
    if action.type is float or getattr(action.type, 'numeric', False):
        return 'number'
    return 'text'


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numeric_text(v, convert=float):
    """Tell whether ``v`` is text that is one number alone (YAML 1.1 reads ``2.0e7`` as text)."""
    if not isinstance(v, str) or len(v) > 40:
        return False
    try:
        return math.isfinite(convert(v))
    except ValueError:
        return False


def _value(path, key, action, v):
    """One value of option ``key`` as its command-line text; of the option's own type."""
    kind = _kind(action)
    if kind == 'int' and not (isinstance(v, int) and not isinstance(v, bool) or
                              _numeric_text(v, int)):
        raise UsageError(f'{path}: {key} must be a whole number, got {v!r:.60}')
    if kind == 'number' and not (_is_number(v) or _numeric_text(v)):
        raise UsageError(f'{path}: {key} must be a number, got {v!r:.60}')
    if kind == 'text' and action.choices and v is False and 'off' in action.choices:
        return 'off'                       # YAML 1.1 reads an unquoted off as false
    if kind == 'text' and (action.choices and not isinstance(v, str)):
        quote = (' (quote it: YAML reads on, off, yes and no as true or false)'
                 if isinstance(v, bool) else '')
        raise UsageError(f'{path}: {key} must be one of {", ".join(map(str, action.choices))}, '
                         f'got {v!r:.60}{quote}')
    if not (isinstance(v, str) or _is_number(v)):
        raise UsageError(f'{path}: {key} must be a number or text, got {v!r:.60}')
    if isinstance(v, float) and not math.isfinite(v):
        raise UsageError(f'{path}: {key} must be finite, got {v!r}')
    return v if isinstance(v, str) else repr(v)


def _number(path, what, v):
    if _numeric_text(v):
        return v.strip()
    if not _is_number(v):
        raise UsageError(f'{path}: {what} must be a number, got {v!r:.60}')
    if isinstance(v, float) and not math.isfinite(v):
        raise UsageError(f'{path}: {what} must be finite, got {v!r}')
    return repr(v)


def _schedule(path, v):
    if isinstance(v, str):
        return v
    if not isinstance(v, dict):
        raise UsageError(f'{path}: schedule must be text or a mapping of gains to [t, value] '
                         'pairs')
    parts = []
    for gain, pts in v.items():
        if gain not in QUANTITIES:
            raise UsageError(f'{path}: schedule {gain!r:.40}: not one of '
                             f'{", ".join(QUANTITIES)}')
        if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) == 2
                                                for p in pts):
            raise UsageError(f'{path}: schedule {gain}: expected a list of [t, value] pairs')
        parts.append(f'{gain}=' + ','.join(f'{_number(path, "schedule " + gain, t)}:'
                                           f'{_number(path, "schedule " + gain, x)}'
                                           for t, x in pts))
    return ';'.join(parts)


def _sets(path, v):
    if not isinstance(v, dict):
        raise UsageError(f'{path}: set must be a mapping of plant parameters to values')
    words = []
    for k, x in v.items():
        if not isinstance(k, str) or not _NAME.match(k):
            raise UsageError(f'{path}: set: {k!r:.40} is not a parameter name')
        words.append(f'--set={k}={_number(path, "set " + k, x)}')
    return words


def _words(path, key, action, v):
    """Return the command-line words of key ``key`` (option ``action``) and value ``v``."""
    opt = '--' + key
    if key == 'set':
        return _sets(path, v)
    if key == 'schedule':
        return [f'{opt}={_schedule(path, v)}']
    if _kind(action) == 'flag':
        if not isinstance(v, bool):
            raise UsageError(f'{path}: {key} is a switch: true or false, got {v!r:.60}')
        return [opt] if v else []
    if isinstance(action, argparse._AppendAction) and isinstance(v, list):
        return [f'{opt}={_value(path, key, action, x)}' for x in v]
    return [f'{opt}={_value(path, key, action, v)}']


def _read(path):
    """Return the bytes of the run file ``path``: a regular file of :data:`MAX_BYTES` at most."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)     # a FIFO must not block the open
    except OSError as e:
        raise UsageError(f'--config {path!r}: {e.strerror or e}') from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise UsageError(f'--config {path!r}: not a regular file')
        with os.fdopen(fd, 'rb') as fh:
            fd = None
            raw = fh.read(MAX_BYTES + 1)
    except OSError as e:
        raise UsageError(f'--config {path!r}: {e.strerror or e}') from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(raw) > MAX_BYTES:
        raise UsageError(f'--config {path!r}: larger than {MAX_BYTES} bytes; not a run file')
    return raw


def load_run_file(path, parser, command='run'):
    """
    Read a run file of ``command`` (of the ``hybrid`` parser ``parser``).

    Returns the options it gives as command-line words, each value of its option's own kind
    (a number for a number, true or false for a switch), so no value can bring words of its
    own into a grammar.
    """
    raw = _read(path)
    try:
        data = load_yaml(raw.decode('utf-8'))
    except UnicodeDecodeError:
        raise UsageError(f'--config {path!r}: not a text file') from None
    except YamlRefused as e:
        raise UsageError(f'--config {path!r}: not a run file: {e}') from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UsageError(f'--config {path!r}: expected a mapping of options, got '
                         f'{type(data).__name__}')
    allowed = file_options(parser, command)
    words, given = [], {}
    for key, v in data.items():
        opt = str(key).replace('_', '-')
        if opt not in allowed:
            raise UsageError(f'--config {path!r}: unknown key {key!r:.60} ({command} takes '
                             f'{", ".join(sorted(allowed))})')
        if opt in given:
            raise UsageError(f'--config {path!r}: {given[opt]!r} and {key!r} are the same '
                             'option; give it once')
        given[opt] = key
        words += _words(path, opt, allowed[opt], v)
    return words


def _exclusive(parser, command):
    """Return the option strings of each mutually exclusive group of ``command``."""
    sub = _commands(parser)[command]
    return [[tuple(a.option_strings) for a in g._group_actions]
            for g in sub._mutually_exclusive_groups]


def expand_config(argv, parser):
    """
    Replace ``--config FILE`` in a command line of ``parser`` by the file's options.

    They go right after the command name, so options typed after them win; an option typed
    from a mutually exclusive group removes the file's choice from that group.
    """
    argv = list(argv)
    if not argv or argv[0] not in config_commands(parser):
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
        words = load_run_file(files[0], parser, argv[0])
        typed = out[1:]
        for group in _exclusive(parser, argv[0]):
            for member in group:
                if any(_names(w, member) for w in typed):
                    others = [m for m in group if m is not member]
                    words = [w for w in words if not any(_names(w, m) for m in others)]
        out[1:1] = words
    return out


def _names(word, member):
    """Tell whether the command-line word ``word`` gives the option ``member`` names."""
    for name in member:
        if name.startswith('--'):
            if word == name or word.startswith(name + '='):
                return True
        elif word.startswith(name) and not word.startswith('--'):
            return True
    return False
