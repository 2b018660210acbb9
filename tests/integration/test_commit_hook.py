"""The commit-message hook (``.githooks/commit-msg``): subject <= 72 characters, then a body."""

from paths import REPO
import pytest

HOOK = f'{REPO}/.githooks/commit-msg'


@pytest.mark.parametrize('text,ok', [
    ('Split launch.py by job\n\nWhy: it held five jobs; measured: 67 tests pass.\n', True),
    ('x' * 72 + '\n\nbody\n', True),
    ('x' * 73 + '\n\nbody\n', False),
    ('A subject and nothing else\n', False),
    ('A subject\n\n# only a comment\n', False),
    ('\n\nbody without a subject\n', False),
])
def test_the_hook_takes_only_a_short_subject_with_a_body(spawn, tmp_path, text, ok):
    msg = tmp_path / 'COMMIT_EDITMSG'
    msg.write_text(text)
    p = spawn.run(['bash', HOOK, str(msg)], capture_output=True, text=True, timeout=30)
    assert (p.returncode == 0) == ok, p.stderr
    if not ok:
        assert len(p.stderr.strip().splitlines()) == 1 and 'commit-msg:' in p.stderr
