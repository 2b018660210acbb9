"""
A sweep stopped by a signal keeps what finished and leaves nothing half-written.

The sweep runs in a session of its own; a terminal's Ctrl-C is SIGINT to that whole process
group (the node processes included), SIGTERM (``kill``) reaches the supervisor alone.  Each
signal is sent once the sweep has finished some points (its final recordings exist), never at
a fixed time.
"""

import json
import os
import signal
import subprocess
import sys
import time

from hybrid_tools.recording import read_recording
from paths import REPO
import pytest

pytestmark = pytest.mark.usefixtures('nodes')
GRID = ','.join(str(n) for n in range(10, 22))                 # 12 points


def _start(out):
    return subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'sweep', '--mq', '-1', '-c',
                             'linear', '--cycles', '3', '--fine-steps', '10', '--jobs', '1',
                             '-N', GRID, '--out', str(out)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _finished(out):
    return sorted((out / 'runs').glob('*.mcap')) if (out / 'runs').exists() else []


def _wait_for_points(p, out, k):
    deadline = time.monotonic() + 180
    while len(_finished(out)) < k:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)


def _nothing_half_written(out):
    assert not list((out / 'runs').glob('*.partial'))
    for f in _finished(out):
        rec = read_recording(str(f))
        assert not rec.truncated, f
        assert any(st.get('state') in ('done', 'overload') for st in rec.status), f


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_the_first_signal_stops_new_points_and_writes_the_partial_table(tmp_path, how):
    out = tmp_path / 's'
    p = _start(out)
    _wait_for_points(p, out, 2)
    if how == 'ctrl-c':
        os.killpg(p.pid, signal.SIGINT)
    else:
        p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=180)
    assert p.returncode == 130, stderr
    assert 'no new sweep point starts' in stderr and 'Traceback' not in stderr
    d = json.loads((out / 'sweep.json').read_text())
    assert d['partial'] is True and d['points'] == 12
    assert 2 <= len(d['results']) < 12                     # it did not run every point
    assert 'PARTIAL: stopped by' in (out / 'sweep.md').read_text()
    assert (out / 'sweep.png').exists()
    _nothing_half_written(out)
    ok = [r for r in d['results'] if not r.get('error')]
    assert {os.path.basename(r['file']) for r in ok} == {f.name for f in _finished(out)}


def test_a_second_ctrl_c_ends_at_once_and_leaves_nothing_half_written(tmp_path):
    out = tmp_path / 's'
    p = _start(out)
    _wait_for_points(p, out, 1)
    os.killpg(p.pid, signal.SIGINT)
    time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)
    p.communicate(timeout=60)
    assert p.returncode == 130
    _nothing_half_written(out)
    left = subprocess.run(['pgrep', '-s', str(p.pid)], capture_output=True, text=True)
    deadline = time.monotonic() + 15
    while left.stdout.split() and time.monotonic() < deadline:
        time.sleep(0.2)
        left = subprocess.run(['pgrep', '-s', str(p.pid)], capture_output=True, text=True)
    assert left.stdout.split() == []


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_a_stopped_scenario_keeps_its_complete_recordings_only(tmp_path, how):
    # a lockstep scenario runs two at a time as a sweep does, and stops as one does; a
    # recording complete under its final name is kept (Ctrl-C the moment it appeared removed
    # it, 3 times of 3: its processes were still ending)
    out = tmp_path / 'sc'
    p = subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'scenario', 'drift', '--out',
                          str(out)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    deadline = time.monotonic() + 180
    while not list(out.glob('drift_*.mcap')) if out.exists() else True:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    first = list(out.glob('drift_*.mcap'))
    if how == 'ctrl-c':
        os.killpg(p.pid, signal.SIGINT)
    else:
        p.send_signal(signal.SIGTERM)
    _, stderr = p.communicate(timeout=180)
    assert p.returncode == 130, stderr
    assert 'Traceback' not in stderr and stderr.strip().splitlines()[-1] == 'hybrid: interrupted'
    assert not (out / 'drift.json').exists()            # no summary of a scenario not run
    assert not list(out.glob('*.partial'))
    left = list(out.glob('drift_*.mcap'))
    assert set(first) <= set(left) and len(left) < 6
    for f in left:
        rec = read_recording(str(f))
        assert not rec.truncated, f
        assert any(st.get('state') in ('done', 'overload') for st in rec.status), f
    deadline = time.monotonic() + 15
    while subprocess.run(['pgrep', '-s', str(p.pid)], capture_output=True,
                         text=True).stdout.split() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert subprocess.run(['pgrep', '-s', str(p.pid)], capture_output=True,
                          text=True).stdout.split() == []
