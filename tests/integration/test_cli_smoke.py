"""
The ``hybrid`` command on its real path: an interpreter, the imports, the exit status.

The cases of each command run in-process (``hybrid_main``); here every command the parser knows
is started once as a user starts it, so a command whose module cannot be imported, or that
exits with a traceback, fails here even if its in-process tests pass.
"""

import json
import os
import sys

from hybrid_tools.cli import build_parser
import pytest


def _commands():
    sub = next(a for a in build_parser()._actions if a.dest == 'cmd')
    return sorted(sub.choices)


@pytest.mark.parametrize('command', _commands())
def test_each_command_starts_and_refuses_a_bad_option_in_one_line(nodes, cli, command):
    # nodes: run, sweep, scenario and replay start node processes when their input is good
    p = cli(command, '--no-such-option', timeout=60)
    assert p.returncode == 2, (p.stdout, p.stderr)
    err = p.stderr.strip()
    # argparse names a missing required option before an unknown one: either is the line
    assert len(err.splitlines()) == 1 and err.startswith('hybrid: error: '), err
    assert 'Traceback' not in p.stderr and p.stdout == ''


def test_no_command_is_a_usage_error(cli):
    p = cli(timeout=60)
    assert p.returncode == 2 and 'Traceback' not in p.stderr and p.stderr.strip()


def test_a_command_that_works_prints_its_result(cli):
    p = cli('roots', '--mq', '-1', '--samples-per-cycle', '10', '-c', 'linear', '--json')
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)['stable'] is False and p.stderr == ''


def _stderr_on_a_terminal(spawn, args, cwd):
    """Run ``hybrid ARGS`` with standard error on a pseudo-terminal; (rc, stdout, stderr)."""
    import pty
    master, slave = pty.openpty()
    p = spawn.Popen([sys.executable, '-m', 'hybrid_tools', *args], stdout=spawn.PIPE,
                    stderr=slave, cwd=cwd)
    os.close(slave)
    err = b''
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:                  # the terminal's other end closed: the command ended
            break
        if not chunk:
            break
        err += chunk
    out = p.communicate(timeout=120)[0]
    os.close(master)
    return p.returncode, out.decode(), err.decode()


def test_atlas_shows_progress_on_a_terminal_only(spawn, cli, tmp_path):
    args = ['atlas', '--values=-2:-0.2:3', '--compensators', 'delay;linear', '--out']
    rc, out, err = _stderr_on_a_terminal(spawn, args + [str(tmp_path / 'a')], tmp_path)
    assert rc == 0, err
    assert '\rpoints [' in err and '6/6' in err
    p = cli(*args, str(tmp_path / 'b'))
    assert p.returncode == 0 and 'points [' not in p.stderr


def test_a_run_silent_for_seconds_says_on_a_terminal_what_it_does(spawn, nodes, tmp_path):
    # a lockstep run of about ten seconds here (start-up alone takes more than the three
    # seconds of silence the heartbeat waits for), which prints nothing until it has ended
    args = ['run', '--mq', '-1', '-N', '40', '-c', 'linear', '--cycles', '80', '--out']
    rc, out, err = _stderr_on_a_terminal(spawn, args + [str(tmp_path / 'a.mcap')], tmp_path)
    assert rc == 0, err
    assert 'run: 3201 samples, 502.7 s of problem time (lockstep' in err, err
    assert err.rstrip(' ').endswith('\r\x1b[K')        # the line was erased before the result
    assert 'outcome: done' in out
    # off a terminal nothing is drawn: tests/unit/test_heartbeat.py
