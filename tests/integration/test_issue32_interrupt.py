"""
A campaign stopped by a signal starts no point after it (issue 32, item 10).

A sweep of two runs at once (``--jobs 2``, reused processes) runs in a session of its own.
Each signal is sent when the sweep has reached a state, never at a fixed time: one point has
finished (its recording is under its final name) and both slots are running a point (two
recordings are being written, ``.partial``).  In that state no third point is between its
start and its recording, so the points that may still write anything are exactly the two
running ones: after the signal no other point's file may appear.  Afterwards the table lists
every complete recording and nothing incomplete is under a final name; after a second Ctrl-C
the process ends within seconds and still writes the table of what finished.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

from hybrid_tools.recording import read_recording
from paths import REPO
import pytest

pytestmark = pytest.mark.usefixtures('nodes')
GRID = ','.join(str(n) for n in range(10, 26))                 # 16 points


def _start(out):
    return subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'sweep', '--mq', '-1', '-c',
                             'linear', '--cycles', '4', '--fine-steps', '10', '--jobs', '2',
                             '-N', GRID, '--out', str(out)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _names(out):
    """Return the final and the partial point names in runs/ (without .mcap, .partial)."""
    runs = out / 'runs'
    names = os.listdir(runs) if runs.is_dir() else []
    final = {n[:-len('.mcap')] for n in names if n.endswith('.mcap')}
    partial = {n[:-len('.mcap.partial')] for n in names if n.endswith('.mcap.partial')}
    return final, partial


def _wait_for_two_running(p, out):
    """Wait until one point is final and two are being written; return the names then."""
    deadline = time.monotonic() + 240
    while True:
        final, partial = _names(out)
        if final and len(partial) == 2:
            return final | partial
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, (final, partial)
        time.sleep(0.01)


class _Watch:
    """Every point name seen in runs/ until the process ends, and its stderr lines."""

    def __init__(self, p, out):
        self.p, self.out, self.seen, self.err = p, out, set(), []
        self.said = threading.Event()
        self.t = threading.Thread(target=self._names, daemon=True)
        self.e = threading.Thread(target=self._stderr, daemon=True)
        self.t.start()
        self.e.start()

    def _names(self):
        while self.p.poll() is None:
            final, partial = _names(self.out)
            self.seen |= final | partial
            time.sleep(0.01)

    def _stderr(self):
        for line in self.p.stderr:
            self.err.append(line)
            if 'no new sweep point starts' in line:
                self.said.set()

    def end(self, timeout):
        self.p.wait(timeout=timeout)
        self.t.join(5)
        self.e.join(5)
        return ''.join(self.err)


def _table_lists_every_complete_point(out):
    runs = out / 'runs'
    assert not list(runs.glob('*.partial'))
    final = sorted(runs.glob('*.mcap'))
    for f in final:                                  # nothing incomplete under a final name
        rec = read_recording(str(f))
        assert not rec.truncated, f
        assert any(st.get('state') in ('done', 'overload') for st in rec.status), f
    d = json.loads((out / 'sweep.json').read_text())
    assert d['partial'] is True and d['points'] == 16
    ok = {os.path.basename(r['file']) for r in d['results'] if not r.get('error')}
    assert ok == {f.name for f in final}
    assert 1 <= len(ok) < 16
    return d


def _no_process_left(pid):
    deadline = time.monotonic() + 15
    while True:
        left = subprocess.run(['pgrep', '-s', str(pid)], capture_output=True, text=True)
        if not left.stdout.split() or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert left.stdout.split() == []


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_no_point_starts_after_the_first_signal(tmp_path, how):
    out = tmp_path / 's'
    p = _start(out)
    before = _wait_for_two_running(p, out)
    if how == 'ctrl-c':
        os.killpg(p.pid, signal.SIGINT)              # a terminal's Ctrl-C: the whole group
    else:
        p.send_signal(signal.SIGTERM)                # kill: the supervisor alone
    t0 = time.monotonic()
    w = _Watch(p, out)
    stderr = w.end(timeout=120)
    took = time.monotonic() - t0
    assert p.returncode == 130, stderr
    assert 'no new sweep point starts' in stderr and 'Traceback' not in stderr
    new = w.seen - before
    assert not new, f'points started after the signal: {sorted(new)}'
    _table_lists_every_complete_point(out)
    # the running points end and nothing else runs: well under one more round of points
    assert took < 60, took
    _no_process_left(p.pid)


def test_a_second_ctrl_c_ends_at_once_and_still_lists_what_finished(tmp_path):
    out = tmp_path / 's'
    p = _start(out)
    before = _wait_for_two_running(p, out)
    w = _Watch(p, out)
    os.killpg(p.pid, signal.SIGINT)
    assert w.said.wait(30), ''.join(w.err)           # the first signal was taken
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.monotonic()
    stderr = w.end(timeout=60)
    assert time.monotonic() - t0 < 20
    assert p.returncode == 130, stderr
    assert 'Traceback' not in stderr and 'internal error' not in stderr
    new = w.seen - before
    assert not new, f'points started after the signals: {sorted(new)}'
    _table_lists_every_complete_point(out)
    _no_process_left(p.pid)
