"""
The command line's contract, tried by construction (issue 32 item 18).

Every command of the real ``hybrid`` parser (``hybrid_tools.cli.build_parser``), nested ones
included, and every option or argument of it that takes a value, are read from the parser
objects: an option added tomorrow is covered because it is in the parser, not because someone
listed it.  Each is fed hostile values of its kind (numbers: NaN, +-inf, 1e308, 5e-324, -1, 0,
2**53 + 1; every kind: empty, 200 000 characters, control characters, newlines and ANSI
escapes; a ``KEY=VALUE`` or JSON grammar: a key given twice and hostile numbers inside it; a
path: a FIFO, /dev/zero, a directory, a symlink, a name with a comma) through
``hybrid_tools.cli.main`` in this process, in a fresh working folder.  The promise checked:

* it ends in bounded time (``pytest-timeout`` per case) with exit status 0, 1 or 2;
* stderr never holds a traceback or ``internal error``, nor a raw escape character;
* exit 2 is one line, ``hybrid: error: ...``, and creates nothing in the folder.

A command that would start processes (``run``, ``sweep``, ``ensemble``, ``scenario``,
``atlas``/``paper --measured``, a Dask client, a replay's ROS context or live server) meets a
:class:`WouldStart` instead: the value passed every check before the start, which is what a
unit test can say (the runs themselves are the integration tier's).  Memory is bounded by the
validators refusing before anything is allocated; an address-space limit would take a child
process, which this tier does not start.

Failures owned by other work in progress are listed, each with its item, in :data:`KNOWN`
(strict: an entry whose case passes fails, so the list shrinks as fixes land).
"""

import argparse
import concurrent.futures
import os
import shutil
import sys
import time

from hybrid_tools.cli import build_parser, main
import pytest

#: the parser walked (built once; ``main`` builds its own each call)
PARSER = build_parser()


class WouldStart(BaseException):
    """Raised where a command would start processes: the value was accepted (no node runs)."""


# ---- the commands and their values, from the parser ----------------------------------------

def _commands(parser, path=()):
    """Yield (command path, parser) of every leaf command, nested subcommands included."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for a in subs:
        for name, sub in a.choices.items():
            yield from _commands(sub, path + (name,))


COMMANDS = dict(_commands(PARSER))


def _takes_value(action):
    return action.nargs != 0 and not isinstance(action, (argparse._HelpAction,
                                                         argparse._SubParsersAction))


def _name(action):
    longs = [o for o in action.option_strings if o.startswith('--')]
    return (longs or action.option_strings or [action.dest])[0]


def _kind(action):
    """Return an option's kind: choice, int, number, grammar, path or text."""
    if action.choices:
        return 'choice'
    if action.type is int:
        return 'int'
    if action.type is float or getattr(action.type, 'numeric', False):
        return 'number'
    if action.dest in GRAMMARS:
        return 'grammar'
    text = f'{action.metavar or ""} {action.help or ""} {action.dest}'
    if action.dest in ('out', 'plot', 'record', 'config', 'file') or any(
            w in text for w in ('FILE', '.png', '.mcap', '.yaml', 'directory', 'PNG')):
        return 'path'
    return 'text'


def _looks_like_grammar(action):
    """Tell whether an option's text says it takes KEY=VALUE items or JSON."""
    text = f'{action.metavar or ""} {action.help or ""}'
    return '=' in text or 'JSON' in text


#: what each command needs to reach its options (a valid, cheap command line); one entry per
#: command of the parser (a new command without one fails :func:`test_every_command_has_a_base`)
BASES = {
    ('roots',): [['--mq', '-1', '-N', '20', '-c', 'linear']],
    ('limit',): [['--mq', '-1', '-c', 'linear']],
    ('bound',): [['--mq', '-1', '-c', 'linear']],
    ('margin',): [['--mq', '-1', '-N', '20', '-c', 'linear']],
    ('locus',): [['--mq', '-1', '-c', 'linear', '--mqs', '-1', '--out', 'l.png']],
    ('filter',): [['-c', 'linear', '--points', '5']],
    ('response',): [['--plant', 'sdof-actuator', '-N', '40', '-c', 'linear', '--excite',
                     'sine:f=1,amp=1']],
    ('compare',): [['--mqs', '-1', '--compensators', 'linear']],
    ('paper',): [['--out', 'pp', '--measured']],
    ('atlas',): [['--values', '-1,-0.5', '--compensators', 'linear', '--jobs', '1',
                  '--out', 'at'],
                 ['--values', '-1,-0.5', '--compensators', 'linear', '--jobs', '1',
                  '--out', 'at', '--measured']],
    ('advise',): [['--range', 'mq=-2:-0.2', '--points', '3', '--compensators', 'linear',
                   '--jobs', '1']],
    ('export',): [['--mq', '-1', '-N', '20', '-c', 'linear']],
    ('plant', 'show'): [['pitch']],
    ('run',): [['--mq', '-1', '-N', '20', '-c', 'linear', '--cycles', '1', '--out', 'r.mcap']],
    ('sweep',): [['--mq', '-1', '-N', '10,12', '-c', 'linear', '--cycles', '1', '--out', 'sw']],
    ('ensemble',): [['--plant', 'rths-benchmark', '-c', 'linear', '--excite',
                     'sine:f=1,amp=1', '--points', '2', '--cycles', '1', '--out', 'en']],
    ('params',): [['--mq', '-1', '-N', '20', '-c', 'linear', '--out', 'p.yaml', '--record',
                   'r.mcap']],
    ('scenario',): [['drift', '--out', 'sc']],
    ('analyze',): [['rec.mcap']],
    ('replay',): [['rec.mcap']],
}

#: hostile forms of each KEY=VALUE or JSON grammar: a key given twice, hostile numbers inside
GRAMMARS = {
    'compensator': ['munroe:taps=2,degree=1,taps=3', 'ats:window=1,window=2',
                    'munroe:taps=9007199254740993,degree=0', 'coeffs:nan,1', 'coeffs:1e308,1',
                    'munroe:taps=2,degree=1,advance=inf', 'ats:every=5e-324',
                    'corrected:mq=-1,mq=-2'],
    'compensators': ['linear;linear', 'coeffs:2,-1;coeffs:2.0,-1.0', ';;', 'linear,linear',
                     'munroe:taps=2,degree=1,taps=3'],
    'schedule': ['tau=0:1,5:2;tau=0:1', 'mq=0:-1,0:-2', 'tau=0:nan', 'tau=0:1e308',
                 'tau=0:1,1e308:2', 'mq=0:-1,5e-324:-2', 'tau=0:1,0.5:2'],
    'excite': ['sine:f=1,amp=1,amp=2', '{"kind": "sine", "params": {"f": 1, "f": 2, "amp": 1}}',
               '{"kind": "sine", "params": {"f": NaN, "amp": 1}}', 'sine:f=nan,amp=1',
               'sine:f=1,amp=1e308', 'chirp:f0=0.1,f1=1,duration=1e308,amp=1',
               'synthetic:seed=9007199254740993,pga=1,duration=1',
               'synthetic:seed=1,pga=1,duration=1,dt=1e-300',
               'synthetic:seed=1,pga=1e308,duration=1', 'record:@fifo', 'record:/dev/zero',
               'record:@dir', 'record:@comma', 'record:@link'],
    'rig': ['benchmark,seed=3,seed=4', '{"seed": 3, "seed": 4}', 'noise=nan',
            'seed=9007199254740993', '{"noise": ["x", 1]}', 'saturation=1e308', '{"bits": NaN}',
            'benchmark,'],
    'link': ['loss=5,loss=6', 'delay=1e308', 'jitter=nan', 'outage=0:1e308'],
    'set': ['k=1', 'k=nan', 'k=1e308', 'k==1'],
    'perturb': ['ke=-1:0', 'ke=1:1e308', 'ke=1:2,ke=1:3', 'ke=nan:1'],
    'guard': ['fallback:munroe:taps=2,degree=1,taps=3', 'fallback:auto:x', 'stop=1'],
    'range': ['mq=-2:-0.2,mq=-1:0', 'mq=nan:0', 'mq=-1e308:0', 'mq=-2:-0.2=1'],
    'values': ['-1:0:9007199254740993', '-1,-1', 'nan', '-1e308:0:3', '-1:0:5e-324'],
    'grid': ['8:30:5e-324', '10,10.0', '1e308', 'nan:1:1'],
    'live': ['::1', '0.0.0.0:0', ':99999', '[::1]:1'],
    'scheduler': ['tcp://127.0.0.1:0', 'tcp://:1', 'tcp://a:99999'],
}

HUGE = 'x' * 200_000
#: every kind's hostile text
TEXT = {'empty': '', 'huge': HUGE, 'newline': 'a\nb', 'ansi': '\x1b[2J\x1b[31mred\x1b[0m',
        'fake-line': 'x\nhybrid: error: fake', 'control': 'a\x07\x08\x7fb'}
#: a number's hostile values
NUMBERS = {'nan': 'nan', 'inf': 'inf', '-inf': '-inf', '1e308': '1e308', '-1e308': '-1e308',
           '5e-324': '5e-324', '-1': '-1', '0': '0', '2**53+1': str(2 ** 53 + 1),
           'digits': '1' * 200_000, **TEXT}
#: a path's hostile values (@NAME: made in the working folder, with the option's extension)
PATHS = {'fifo': '@fifo', 'dev-zero': '/dev/zero', 'dir': '@dir', 'symlink': '@link',
         'comma': '@comma', 'dangling': '@dangling', **TEXT}


def _extension(cmd, action):
    """Return the extension the base gives the option (``.png`` for l.png), or ''."""
    for base in BASES.get(cmd, ()):
        for i, w in enumerate(base):
            if w in action.option_strings and i + 1 < len(base):
                return os.path.splitext(base[i + 1])[1]
    return {'plot': '.png', 'config': '.yaml', 'file': '.mcap'}.get(action.dest, '')


def _values(cmd, action):
    kind = _kind(action)
    if kind in ('int', 'number'):
        return dict(NUMBERS)
    if kind == 'choice':
        return dict(TEXT, near=f'{sorted(map(str, action.choices))[0]}\n')
    if kind == 'path':
        return dict(PATHS)
    vals = dict(TEXT, nan='nan', **{'1e308': '1e308', '-1': '-1', '2**53+1': str(2 ** 53 + 1)})
    if kind == 'grammar':
        vals.update({f'g{i}': v for i, v in enumerate(GRAMMARS[action.dest])})
    return vals


def _groups():
    """Yield (command, base index, option dest, [value names]) of every option of the walk."""
    for cmd, sub in COMMANDS.items():
        for b in range(len(BASES.get(cmd, [[]]))):
            for action in sub._actions:
                if _takes_value(action):
                    yield cmd, b, action, list(_values(cmd, action))


def _cid(cmd, b, action, vname):
    return f'{" ".join(cmd)}{"*" * b} {_name(action)} {vname}'


def _group_params():
    for cmd, b, action, vnames in _groups():
        yield pytest.param(cmd, b, action.dest, id=_cid(cmd, b, action, '*')[:-2])


def _known_params():
    for cmd, b, action, vnames in _groups():
        for v in vnames:
            cid = _cid(cmd, b, action, v)
            if cid in KNOWN:
                yield pytest.param(cmd, b, action.dest, v, id=cid, marks=pytest.mark.xfail(
                    strict=True, reason=KNOWN[cid]))


# ---- known failures of other items (ONE list: remove an entry when its fix lands) ----------

#: case id -> 'issue 32 item N: what'; strict, so a case that starts to pass says so
KNOWN = {}


# ---- running one case ---------------------------------------------------------------------

def _would_start(*args, **kwargs):
    raise WouldStart('would start processes')


class WouldCompute(BaseException):
    """Raised where a model command's long computation would start: the value was accepted."""


def _would_compute(*args, **kwargs):
    raise WouldCompute('would compute')


def _heavy():
    """
    Return the exact analyses that take a second or more (limits, bounds, margins, loci, atlases).

    A value that reaches them passed every check of its command; their own behaviour at the
    edges is the business of their tests (``test_bands``, ``test_margin``, ...), and running
    them for each of some 5 000 cases would take the fast tier ten minutes.
    """
    from compensators import rates
    from hybrid_tools import figures, paper
    from hybrid_tools.commands import design
    named = ((rates, ('stability_limit', 'accuracy_bound', 'delay_margin', 'limit_and_bands',
                      'unstable_bands')),
             (figures, ('locus_figure',)), (paper, ('write_paper',)),
             (design, ('evaluate_points',)))
    return [getattr(m, n) for m, names in named for n in names if hasattr(m, n)]


def _launchers():
    """Return the objects whose call starts processes, a ROS context or a network peer."""
    import hybrid_common.live as live
    from hybrid_tools import campaign, launch, pool
    found = [launch.run_loop, campaign.run_points, campaign.run_sweep, campaign._connect,
             pool.LoopPool, concurrent.futures.ProcessPoolExecutor, live.LiveServer]
    try:
        import rclpy
        found.append(rclpy.Context)
    except ImportError:
        pass
    return found


_BINDINGS = []


def _bindings():
    """Return every (module, name) of ours bound to a launcher (found once)."""
    if not _BINDINGS:
        stubs = {id(f): _would_start for f in _launchers()}
        stubs.update({id(f): _would_compute for f in _heavy()})
        for mod in list(sys.modules.values()):
            name = getattr(mod, '__name__', '') or ''
            if name.startswith(('hybrid_tools', 'hybrid_common', 'compensators', 'rclpy')):
                _BINDINGS.extend((mod, attr, stubs[id(val)]) for attr, val in
                                 list(vars(mod).items()) if id(val) in stubs)
    return _BINDINGS


@pytest.fixture
def contained(monkeypatch, tmp_path):
    """Give a fresh working folder where every way of starting processes raises WouldStart."""
    import _posixsubprocess
    import subprocess
    for mod, attr, stub in _bindings():
        monkeypatch.setattr(mod, attr, stub)
    for owner, attr in ((_posixsubprocess, 'fork_exec'), (subprocess, '_fork_exec'),
                        (os, 'posix_spawn'), (os, 'posix_spawnp'), (os, 'fork'),
                        (os, 'system')):
        monkeypatch.setattr(owner, attr, _would_start)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr('hybrid_tools.cli.build_parser', lambda: PARSER)
    return tmp_path


def _make(path, what, ext):
    """Make the hostile file ``@what`` in the working folder ``path``; return its name."""
    name = {'comma': f'a,b{ext}', 'fifo': f'fifo{ext}', 'dir': f'dir{ext}',
            'link': f'link{ext}', 'dangling': f'dangling{ext}'}[what]
    p = path / 'fx' / name
    p.parent.mkdir(exist_ok=True)
    if what == 'fifo':
        os.mkfifo(p)
    elif what == 'dir':
        p.mkdir()
    elif what == 'link':
        (path / 'fx' / 'target').write_text('x,y\n1,2\n')
        os.symlink(path / 'fx' / 'target', p)
    elif what == 'dangling':
        os.symlink(path / 'fx' / 'nowhere', p)
    elif what == 'comma':
        p.write_text('0,0\n1,1\n')
    return str(p)


def _resolve(path, text, ext):
    if text.startswith('@'):
        return _make(path, text[1:], ext)
    if ':@' in text:
        head, _, what = text.partition(':@')
        return f'{head}:{_make(path, what, ".csv")}'
    return text


def _tree(root):
    out = set()
    for d, dirs, files in os.walk(root):
        for n in dirs + files:
            out.add(os.path.relpath(os.path.join(d, n), root))
    return out


def _argv(cmd, b, action, value):
    base = list(BASES.get(cmd, [[]])[b])
    # drop the base's own value of this option and of every option exclusive with it
    sub = COMMANDS[cmd]
    drop = set(action.option_strings)
    for g in sub._mutually_exclusive_groups:
        if action in g._group_actions:
            for a in g._group_actions:
                drop.update(a.option_strings)
    out, i = [], 0
    while i < len(base):
        if base[i] in drop:
            i += 2
            continue
        out.append(base[i])
        i += 1
    if action.option_strings:
        return [*cmd, *out, f'{_name(action)}={value}']
    # a positional: the base's first word is its value (analyze FILE, scenario NAME)
    return [*cmd, *out[1:], '--', value]


#: wall seconds one value may take (the item's pytest-timeout bounds a hang)
PER_VALUE = 10.0


def _broken(root, capsys, cmd, b, action, vname):
    """Run one case; return what breaks the contract ('' if nothing)."""
    value = _resolve(root, _values(cmd, action)[vname], _extension(cmd, action))
    argv = _argv(cmd, b, action, value)
    before = _tree(root)
    capsys.readouterr()
    t0 = time.monotonic()
    try:
        rc = main(argv)
    except (WouldStart, WouldCompute):
        rc = 'accepted'
    secs = time.monotonic() - t0
    _, err = capsys.readouterr()
    made = _tree(root) - before
    for p in sorted(made, key=len, reverse=True):      # the next value starts clean
        full = os.path.join(root, p)
        if os.path.isdir(full) and not os.path.islink(full):
            shutil.rmtree(full, ignore_errors=True)
        elif os.path.lexists(full):
            os.unlink(full)
    shutil.rmtree(root / 'fx', ignore_errors=True)
    if 'Traceback' in err or 'internal error' in err:
        return err.strip()[:300]
    if '\x1b' in err:
        return f'a raw escape on stderr: {err[:200]!r}'
    if secs > PER_VALUE:
        return f'took {secs:.1f} s'
    if rc == 'accepted':
        return ''
    if rc not in (0, 1, 2):
        return f'exit {rc}'
    if rc == 2:
        lines = err.strip().splitlines()
        if len(lines) != 1 or not lines[0].startswith('hybrid: error: '):
            return f'exit 2 without one error line: {err[:200]!r}'
        if made:
            return f'exit 2 made {sorted(made)[:3]}'
    return ''


def _action(cmd, dest):
    return next(a for a in COMMANDS[cmd]._actions if a.dest == dest and _takes_value(a))


@pytest.mark.timeout(120)
@pytest.mark.parametrize('cmd,b,dest', list(_group_params()))
def test_every_option_keeps_the_contract(contained, capsys, cmd, b, dest):
    action = _action(cmd, dest)
    broken = {}
    for vname in _values(cmd, action):
        if _cid(cmd, b, action, vname) not in KNOWN:
            why = _broken(contained, capsys, cmd, b, action, vname)
            if why:
                broken[_cid(cmd, b, action, vname)] = why
    assert not broken, '\n'.join(f'{k}: {v}' for k, v in broken.items())


@pytest.mark.timeout(60)
@pytest.mark.parametrize('cmd,b,dest,vname', list(_known_params()))
def test_a_known_failure_still_fails(contained, capsys, cmd, b, dest, vname):
    why = _broken(contained, capsys, cmd, b, _action(cmd, dest), vname)
    assert not why, why


# ---- the walk itself -----------------------------------------------------------------------

def test_every_command_has_a_base():
    missing = sorted(' '.join(c) for c in COMMANDS if c not in BASES)
    assert not missing, f'give these commands a cheap valid command line in BASES: {missing}'


def test_every_grammar_option_has_its_hostile_forms():
    lacking = sorted({a.dest for sub in COMMANDS.values() for a in sub._actions
                      if _takes_value(a) and not a.choices and _looks_like_grammar(a)
                      and a.type is None and a.dest not in GRAMMARS})
    assert not lacking, f'options that take KEY=VALUE or JSON without GRAMMARS forms: {lacking}'


def test_the_walk_covers_every_option_that_takes_a_value():
    groups = list(_groups())
    seen = {(cmd, a.dest) for cmd, _, a, _ in groups}
    for cmd, sub in COMMANDS.items():
        for a in sub._actions:
            if _takes_value(a):
                assert (cmd, a.dest) in seen, (cmd, a.dest)
    assert len(COMMANDS) >= 20 and sum(len(v) for *_, v in groups) > 2000


def test_every_known_failure_names_a_case_of_the_walk():
    cases = {_cid(cmd, b, a, v) for cmd, b, a, vs in _groups() for v in vs}
    assert not sorted(set(KNOWN) - cases)
    assert all(r.startswith('issue 32 item ') for r in KNOWN.values())
