"""
The README and the pages under ``docs/`` are executed.

A documented command that stops working fails the suite.  The rules of the annotations are in
``docblocks.py``.  Each page's commands run in a temporary folder of their own holding only a
``scripts`` link to this repository's scripts, with the environment of a fresh login shell (no
ROS or virtual environment sourced), so a command works here exactly when it works for a user
who types it at the top of a clone.  Links and images of the pages must point at files and
headings that exist.  Here, in the fast tier: the rules, the links, and the facts that drift
when code moves (every module named in ``docs/architecture.md``, every command and every
compensator in the pages, every test file they name present).
"""

import os
import re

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


def _pages_text():
    return '\n'.join((REPO / page).read_text(encoding='utf-8') for page in docblocks.PAGES)


def _package_modules():
    """Each module of the workspace's packages as architecture.md names it (``commands/x.py``)."""
    src = REPO / 'hybrid_ws' / 'src'
    out = []
    for pkg in sorted(p.parent.name for p in src.glob('*/package.xml')):
        root = src / pkg / pkg
        for path in sorted(root.rglob('*.py')):
            rel = path.relative_to(root).as_posix()
            if rel != '__init__.py':
                out.append((pkg, rel))
    return out


def test_every_module_is_named_in_the_architecture_page():
    text = (REPO / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    missing = [f'{pkg}/{rel}' for pkg, rel in _package_modules() if f'`{rel}`' not in text]
    assert not missing, f'docs/architecture.md does not name: {", ".join(missing)}'


def test_every_command_is_in_the_pages():
    from hybrid_tools.cli import build_parser
    sub = next(a for a in build_parser()._actions if a.dest == 'cmd')
    text = _pages_text()
    arch = (REPO / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    missing = [c for c in sorted(sub.choices)
               if f'hybrid {c}' not in text or f'`{c}`' not in arch]
    assert not missing, f'commands the pages (or the architecture page) do not name: {missing}'


def test_every_compensator_is_in_the_table_of_the_analysis_page():
    from compensators.compensator import COMPENSATOR_HELP, KINDS, parse_compensator
    rows = re.findall(r'^\| `([^`]+)` \|', (REPO / 'docs' / 'analysis.md').read_text(
        encoding='utf-8'), re.M)
    names = [n.strip().split(':')[0].split('[')[0] for n in COMPENSATOR_HELP.split(', ')]
    table = {r.split(':')[0] for r in rows}
    assert set(names) <= table, f'not in the table: {sorted(set(names) - table)}'
    kinds = {parse_compensator(r.replace('[,advance=A]', '').replace('N', '3').replace(
        'Q', '1').replace('C0,C1,...', '1').replace('X', '0').replace('Y', '-1')).kind
        for r in rows if r.split(':')[0] in names}
    assert kinds == set(KINDS)


def test_every_test_file_the_pages_name_exists():
    named = set(re.findall(r'\btests/[a-z_/]+\.py', _pages_text()))     # not tests/FILE.py
    assert named, 'the pages name no test file: the pattern is wrong'
    missing = sorted(p for p in named if not (REPO / p).is_file())
    assert not missing, f'the pages name test files that do not exist: {missing}'


def test_the_module_check_finds_a_module_left_out(monkeypatch):
    import sys
    mod = sys.modules[__name__]
    monkeypatch.setattr(mod, '_package_modules', lambda: [('compensators', 'brand_new.py')])
    with pytest.raises(AssertionError, match='compensators/brand_new.py'):
        test_every_module_is_named_in_the_architecture_page()
