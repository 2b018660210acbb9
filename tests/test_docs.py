"""
The README and the pages under ``docs/`` are executed.

A documented command that stops working fails the suite.  The rules of the annotations are in
``docblocks.py``.  Each page's commands run in a temporary folder of their own holding only a
``scripts`` link to this repository's scripts, with the environment of a fresh login shell (no
ROS or virtual environment sourced), so a command works here exactly when it works for a user
who types it at the top of a clone.  Links and images of the pages must point at files and
headings that exist.
"""

import os
import re
import subprocess

import docblocks
import pytest

REPO = docblocks.REPO
#: seconds one documented command may take
COMMAND_TIMEOUT = 900
#: a user's fresh shell: nothing of the project's environment
ENV = {'PATH': '/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin',
       'HOME': os.environ.get('HOME', '/root'), 'LANG': 'C.UTF-8', 'MPLBACKEND': 'Agg'}


def test_every_block_follows_the_rules():
    for page in docblocks.PAGES:
        steps, skips = docblocks.plan(page)          # DocError names the block
        for s in skips:
            path, name = s.test.split('::')
            text = (REPO / path).read_text(encoding='utf-8')
            assert re.search(rf'^def {re.escape(name)}\(', text, re.M), \
                f'{s.block.where}: {s.test} does not exist'


def test_the_rules_are_enforced(tmp_path, monkeypatch):
    # a bash block without an annotation, and an output that does not follow a run, are errors
    monkeypatch.setattr(docblocks, 'REPO', tmp_path)
    (tmp_path / 'a.md').write_text('text\n\n```bash\nls\n```\n')
    with pytest.raises(docblocks.DocError, match='a.md:3: a bash block needs'):
        docblocks.plan('a.md')
    (tmp_path / 'b.md').write_text('<!-- doc: output -->\n```text\nx\n```\n')
    with pytest.raises(docblocks.DocError, match='must follow a run block'):
        docblocks.plan('b.md')


def test_output_matching():
    out = 'a 1.5 s\nnoise\nresult:   7 of 9\nend'
    assert docblocks.missing_lines('a ... s\nresult: 7 of ...', out) is None
    assert docblocks.missing_lines('result: 7 of 9\na 1.5 s', out) == 'a 1.5 s'   # in order
    assert docblocks.missing_lines('result: 8 of 9', out) == 'result: 8 of 9'


_LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')


def _anchors(path):
    """Return GitHub's heading anchors of a Markdown page."""
    out, fenced = set(), False
    for line in path.read_text(encoding='utf-8').split('\n'):
        if line.startswith('```'):
            fenced = not fenced
        if fenced or not line.startswith('#'):
            continue
        title = line.lstrip('#').strip().lower()
        out.add(re.sub(r'[^\w\- ]', '', title).replace(' ', '-'))
    return out


def test_links_and_images_resolve():
    bad = []
    for page in docblocks.PAGES:
        here = (REPO / page).parent
        text = re.sub(r'```.*?```', '', (REPO / page).read_text(encoding='utf-8'), flags=re.S)
        for target in _LINK.findall(text):
            if re.match(r'[a-z]+:', target):
                continue                                  # an address, not ours to check
            path, _, anchor = target.partition('#')
            dest = (here / path).resolve() if path else REPO / page
            if not dest.exists():
                bad.append(f'{page}: {target}: no such file')
            elif anchor and dest.suffix == '.md' and anchor not in _anchors(dest):
                bad.append(f'{page}: {target}: no such heading')
    assert not bad, '\n'.join(bad)


def _folder(tmp_path):
    os.symlink(REPO / 'scripts', tmp_path / 'scripts')
    return tmp_path


def _sh(command, cwd):
    return subprocess.run(['bash', '-c', command], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=COMMAND_TIMEOUT, stdin=subprocess.DEVNULL)


@pytest.mark.integration
@pytest.mark.parametrize('page', docblocks.PAGES)
def test_the_commands_of_a_page_run_as_printed(tmp_path, page):
    steps, _ = docblocks.plan(page)
    if not any(s.kind == 'run' for s in steps):
        pytest.skip(f'{page} has no command to run')
    cwd = _folder(tmp_path)
    for step in steps:
        if step.kind == 'file':
            (cwd / step.name).write_text(step.block.text + '\n', encoding='utf-8')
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


@pytest.mark.integration
def test_the_demo_runs_as_printed(tmp_path):
    # the README's main command, exactly as printed, from a folder of its own
    cwd = _folder(tmp_path)
    p = _sh('./scripts/demo', cwd)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    assert p.stdout.startswith('demo: about a minute')
    for part in ('paper/paper.md', 'runs/case3_n10.mcap', 'runs/case3_n20.mcap'):
        assert (cwd / 'out' / part).exists(), part
    assert 'verdict: UNSTABLE' in p.stdout and 'verdict: stable' in p.stdout
    # a second demo keeps the first one's results unless told to replace them
    before = (cwd / 'out' / 'runs' / 'case3_n10.mcap').stat().st_mtime_ns
    q = _sh('./scripts/demo', cwd)
    assert q.returncode == 2 and 'already holds results' in q.stderr
    assert (cwd / 'out' / 'runs' / 'case3_n10.mcap').stat().st_mtime_ns == before


_INLINE = re.compile(r'`(scripts/[\w.-]+)((?: [^`]*)?)`')


def _inline_commands():
    for page in docblocks.PAGES:
        text = re.sub(r'```.*?```', '', (REPO / page).read_text(encoding='utf-8'), flags=re.S)
        for m in _INLINE.finditer(text):
            yield page, m.group(1), m.group(2).strip()


def test_every_script_the_pages_name_exists():
    missing = {(page, script) for page, script, _ in _inline_commands()
               if not (REPO / script).exists()}
    assert not missing, missing


def test_every_hybrid_command_in_the_prose_parses():
    # commands in tables and sentences are not run (the blocks are), but each must still be
    # one the tool accepts as typed: its options and values exist
    import shlex
    from hybrid_tools.cli import build_parser
    from hybrid_tools.errors import UsageError
    bad, seen = [], 0
    for page, script, rest in _inline_commands():
        if script != 'scripts/hybrid' or not rest or '...' in rest or 'HOST' in rest:
            continue
        argv = shlex.split(rest)
        try:
            build_parser().parse_args(argv)
            seen += 1
        except UsageError as e:
            bad.append(f'{page}: scripts/hybrid {rest}: {e}')
        except SystemExit:                      # --help
            seen += 1
    assert not bad, '\n'.join(bad)
    assert seen >= 15
