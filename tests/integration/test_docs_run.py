"""The docs' command blocks run as printed, and the demo (rules: ``support/docblocks.py``)."""

import os
import re
import subprocess

import docblocks
import pytest

REPO = docblocks.REPO
COMMAND_TIMEOUT = 900
ENV = {'PATH': '/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin',
       'HOME': os.environ.get('HOME', '/root'), 'LANG': 'C.UTF-8', 'MPLBACKEND': 'Agg'}
_LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')
_INLINE = re.compile(r'`(scripts/[\w.-]+)((?: [^`]*)?)`')


def _folder(tmp_path):
    os.symlink(REPO / 'scripts', tmp_path / 'scripts')
    return tmp_path


def _sh(command, cwd):
    return subprocess.run(['bash', '-c', command], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=COMMAND_TIMEOUT, stdin=subprocess.DEVNULL)


WALL_PAGES = docblocks.wall_clock_pages()


@pytest.mark.usefixtures('nodes')
@pytest.mark.parametrize('page', docblocks.PAGES)
def test_the_commands_of_a_page_run_as_printed(tmp_path, page):
    # every block but those with a wall-clock run (below: alone, in the suite's first phase);
    # a block is self-contained against the other kind (a wall block's files are its own)
    _run_page(tmp_path, page, wall=False)


@pytest.mark.usefixtures('wall_clock')
@pytest.mark.parametrize('page', WALL_PAGES)
def test_the_wall_clock_blocks_of_a_page_run_as_printed(tmp_path, page):
    _run_page(tmp_path, page, wall=True)


def _run_page(tmp_path, page, wall):
    steps, _ = docblocks.plan(page)
    mine = [s for s in steps if s.kind == 'run' and docblocks.on_wall_clock(s) == wall]
    if not mine:
        pytest.skip(f'{page} has no {"wall-clock " if wall else ""}command to run')
    cwd = _folder(tmp_path)
    for step in steps:
        if step.kind == 'file':
            (cwd / step.name).write_text(step.block.text + '\n', encoding='utf-8')
            continue
        if docblocks.on_wall_clock(step) != wall:
            continue
        commands = step.block.commands()
        if step.root and os.geteuid() != 0:
            continue                                # doc: run root; this suite runs as root
        block_said = ''
        for command in commands:
            p = _sh(command, cwd)
            said = p.stdout + p.stderr
            assert p.returncode == step.status, \
                f'{step.block.where}: `{command}` exited {p.returncode}:\n{said[-3000:]}'
            assert 'Traceback' not in said, f'{step.block.where}: `{command}`:\n{said[-3000:]}'
            block_said += said
        if step.output is not None:
            miss = docblocks.missing_lines(step.output.text, block_said)
            assert miss is None, (f'{step.output.where}: the block did not print {miss!r}; '
                                  f'it printed:\n{block_said[-3000:]}')


@pytest.mark.usefixtures('nodes')
def test_the_demo_runs_as_printed(tmp_path):
    # the README's main command, exactly as printed, from a folder of its own
    cwd = _folder(tmp_path)
    p = _sh('./scripts/demo', cwd)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    assert p.stdout.startswith('demo: about a minute and a half')
    for part in ('scenario/drift.json', 'scenario/drift.png', 'scenario/helicopter.json'):
        assert (cwd / 'out' / part).exists(), part
    for part in ('paper/paper.md', 'runs/case3_n10.mcap', 'runs/case3_n20.mcap'):
        assert (cwd / 'out' / part).exists(), part
    assert 'verdict: UNSTABLE' in p.stdout and 'verdict: stable' in p.stdout
    # a second demo keeps the first one's results unless told to replace them
    before = (cwd / 'out' / 'runs' / 'case3_n10.mcap').stat().st_mtime_ns
    q = _sh('./scripts/demo', cwd)
    assert q.returncode == 2 and 'already holds results' in q.stderr
    assert (cwd / 'out' / 'runs' / 'case3_n10.mcap').stat().st_mtime_ns == before
