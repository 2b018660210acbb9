"""Checks of what a command printed, shared by the in-process and the child-process tests."""


def one_line_usage(p):
    """Return the one line a usage error printed; fail unless it is exit 2, one line, no trace."""
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in p.stderr, p.stderr
    assert 'internal error' not in lines[0], lines[0]
    return lines[0]
