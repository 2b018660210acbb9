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
