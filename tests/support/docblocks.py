r"""
The command blocks of the README and the pages under ``docs/``, read as a user reads them.

Every fenced ``bash`` block carries an annotation, an HTML comment on the nearest non-blank
line above its fence (invisible on GitHub):

``<!-- doc: run -->``
    Each command of the block (a line, with ``\`` continuations joined; comments and blank
    lines skipped) is run by bash in the page's temporary folder, exactly as printed, and must
    exit 0.  ``<!-- doc: run exit=2 -->``: each must exit 2 instead; ``root``: the commands
    need root (network namespaces), and are not run by anyone else.
``<!-- doc: skip "why" tests/FILE.py::TEST -->``
    Not runnable here as printed (several machines, the whole suite); the named test covers
    it and must exist.

Other blocks take part too:

``<!-- doc: output -->`` before a ``text`` block
    What the commands of the run block before it print (standard output and standard error
    of each, one command after the other).  Each non-blank line must be found, in order,
    among the output's lines; ``...`` in a line stands for any text.
``<!-- doc: file NAME -->`` before any block
    The block is written to ``NAME`` in the page's folder before the next command runs.

A page's blocks run in order in one folder, so a later command can read what an earlier one
wrote.  This module only parses; ``test_docs.py`` runs them.
"""

import dataclasses
import pathlib
import re
import shlex

REPO = pathlib.Path(__file__).resolve().parents[2]
#: the pages whose blocks are checked
PAGES = ('README.md',) + tuple(sorted(str(p.relative_to(REPO))
                                      for p in (REPO / 'docs').glob('*.md')))

_FENCE = re.compile(r'^(```+)\s*([\w-]*)\s*$')
_NOTE = re.compile(r'^<!--\s*doc:\s*(.*?)\s*-->\s*$')


class DocError(ValueError):
    """A page's block or annotation does not follow the rules above."""


@dataclasses.dataclass
class Block:
    """One fenced block: where it is, its language, its text and its annotation."""

    page: str
    line: int                   # line number of the opening fence (1-based)
    lang: str
    text: str
    note: str                   # the annotation's words, '' if none

    @property
    def where(self):
        return f'{self.page}:{self.line}'

    def commands(self):
        """Return the block's commands: continuations joined, comments and blanks left out."""
        out, cur = [], ''
        for raw in self.text.split('\n'):
            line = raw.rstrip()
            if not cur and (not line.strip() or line.lstrip().startswith('#')):
                continue
            if line.endswith('\\'):
                cur += line[:-1] + ' '
                continue
            out.append((cur + line).strip())
            cur = ''
        if cur:
            raise DocError(f'{self.where}: a command ends in a continuation')
        return out


def blocks(page):
    """Return every fenced block of ``page`` (a path relative to the repository)."""
    lines = (REPO / page).read_text(encoding='utf-8').split('\n')
    found, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang, start = m.group(1), m.group(2), i
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != fence:
            j += 1
        if j == len(lines):
            raise DocError(f'{page}:{start + 1}: the block is never closed')
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        note = _NOTE.match(lines[k]) if k >= 0 else None
        found.append(Block(page, start + 1, lang, '\n'.join(lines[start + 1:j]),
                           note.group(1) if note else ''))
        i = j + 1
    return found


@dataclasses.dataclass
class Step:
    """One thing to do for a page: write a file, or run a block's commands and check them."""

    block: Block
    kind: str                   # 'file', 'run'
    name: str = ''              # the file's name
    status: int = 0
    root: bool = False          # needs root (network namespaces)
    output: Block = None        # the expected output of the last command


@dataclasses.dataclass
class Skip:
    """A block not run here, the reason and the test that covers it."""

    block: Block
    why: str
    test: str


def plan(page):
    """Return (steps, skips) of ``page``; :class:`DocError` for a block against the rules."""
    steps, skips = [], []
    for b in blocks(page):
        words = shlex.split(b.note) if b.note else []
        kind = words[0] if words else ''
        if kind == 'file':
            if len(words) != 2 or '/' in words[1]:
                raise DocError(f'{b.where}: doc: file takes one plain file name')
            steps.append(Step(b, 'file', name=words[1]))
        elif kind == 'output':
            if not steps or steps[-1].kind != 'run' or steps[-1].output is not None:
                raise DocError(f'{b.where}: doc: output must follow a run block')
            steps[-1].output = b
        elif kind == 'run':
            if b.lang != 'bash':
                raise DocError(f'{b.where}: doc: run is for bash blocks')
            code, root = 0, False
            for w in words[1:]:
                if w == 'root':
                    root = True
                elif re.fullmatch(r'exit=\d+', w):
                    code = int(w.split('=')[1])
                else:
                    raise DocError(f'{b.where}: doc: run takes exit=N and root, not {w!r}')
            if not b.commands():
                raise DocError(f'{b.where}: a run block without a command')
            steps.append(Step(b, 'run', status=code, root=root))
        elif kind == 'skip':
            if len(words) != 3 or '::' not in words[2]:
                raise DocError(f'{b.where}: doc: skip takes "why" and tests/FILE.py::TEST')
            skips.append(Skip(b, words[1], words[2]))
        elif kind:
            raise DocError(f'{b.where}: unknown annotation doc: {kind}')
        elif b.lang == 'bash':
            raise DocError(f'{b.where}: a bash block needs doc: run or doc: skip "why" TEST')
    return steps, skips


def on_wall_clock(step):
    """Tell whether a run step starts a run on the wall clock (such blocks run alone)."""
    return step.kind == 'run' and any('--clock wall' in c for c in step.block.commands())


def wall_clock_pages():
    """Return the pages of :data:`PAGES` with a block that runs on the wall clock."""
    return tuple(page for page in PAGES if any(on_wall_clock(s) for s in plan(page)[0]))


def _line_pattern(expected):
    parts = [re.escape(p) for p in ' '.join(expected.split()).split('...')]
    return re.compile(r'\s*' + r'.*?'.join(parts).replace(r'\ ', r'\s+') + r'\s*$')


def missing_lines(expected, actual):
    """
    Return the first expected line not found in order in ``actual``, or None.

    Lines are compared with runs of white space as one space and ``...`` as any text; the
    expected lines must appear in the order given, other lines may come between them.
    """
    got = actual.split('\n')
    at = 0
    for want in expected.split('\n'):
        if not want.strip() or want.strip() == '...':
            continue
        pat = _line_pattern(want)
        while at < len(got) and not pat.match(got[at]):
            at += 1
        if at == len(got):
            return want
        at += 1
    return None
