"""
The live view with real runs (issue 32, items 8, 15 and 17).

A run that waits for a viewer longer than its stall limit is waited for, not killed; viewers
that subscribe and read nothing, as many as the server takes, do not slow a lockstep run and
one more is refused; a live replay says what each viewer got and dropped, and a viewer that
reads gets every message of the recording, counted by the viewer itself.
"""

import re
import socket
import subprocess
import sys
import threading
import time

from hybrid_common.live import MAX_VIEWERS
from hybrid_tools.recording import scan_messages
import pytest
from wsclient import connect_until_up, stuck_viewer, SUBPROTOCOL, watch

pytestmark = pytest.mark.usefixtures('nodes')

SMALL = ('run', '-N', '20', '--mq', '-1', '--cycles', '3', '--fine-steps', '5')
# 40 cycles of 20 samples, 50 states each: about 42 000 messages, far beyond a backlog
BIG = ('run', '-N', '20', '--mq', '-1', '--cycles', '40', '--fine-steps', '50')


def _served(out):
    """Return (served, (sent, of, dropped) of the one viewer fed) from a replay's output."""
    served = int(re.search(r'served (\d+) messages from ', out).group(1))
    views = [tuple(int(x or 0) for x in v) for v in
             re.findall(r'viewer \d+: (\d+) of (\d+) sent(?:, (\d+) dropped)?', out)]
    fed = [v for v in views if v[1]]        # connect_until_up's probe got none
    assert len(fed) == 1, out
    return served, fed[0]


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _start(args):
    from paths import REPO
    return subprocess.Popen([sys.executable, '-m', 'hybrid_tools', *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_live_wait_longer_than_the_stall_limit_is_waited_for(tmp_path, cli):
    out = tmp_path / 'w.mcap'
    t0 = time.monotonic()
    p = cli(*SMALL, '--out', out, '--live', f'127.0.0.1:{_free_port()}', '--live-wait', '20',
            '--stall-timeout', '10', timeout=180)
    assert p.returncode == 0, p.stderr      # it waited 20 s for a viewer, with a 10 s limit
    assert time.monotonic() - t0 > 20
    assert 'live view: no viewer watched' in p.stdout


def test_idle_viewers_do_not_slow_a_lockstep_run_and_a_replay_loses_nothing(tmp_path, cli):
    import websockets
    from websockets.sync.client import connect
    plain = tmp_path / 'plain.mcap'
    t0 = time.monotonic()
    q = cli(*BIG, '--out', plain, timeout=600)
    t_plain = time.monotonic() - t0
    assert q.returncode == 0, q.stderr
    port = _free_port()
    url = f'ws://127.0.0.1:{port}'
    live = tmp_path / 'live.mcap'
    t0 = time.monotonic()
    p = _start(BIG + ('--out', str(live), '--live', f'127.0.0.1:{port}', '--live-wait', '25'))
    try:
        connect_until_up(url, timeout=30)
        done = lambda: p.poll() is not None           # noqa: E731
        ths = [threading.Thread(target=stuck_viewer, args=(url, done, 600), daemon=True)
               for _ in range(MAX_VIEWERS)]
        for th in ths:
            th.start()
        time.sleep(1.0)
        with pytest.raises(websockets.InvalidStatus) as e:
            for _ in range(3):                          # one more than the bound, at least
                with connect(url, subprotocols=[SUBPROTOCOL], proxy=None, open_timeout=5):
                    time.sleep(0.5)
        assert e.value.response.status_code == 503
        out, err = p.communicate(timeout=600)
    finally:
        p.kill()
    t_live = time.monotonic() - t0
    assert p.returncode == 0, err
    # the live run waits for the first subscription (a stuck viewer's) and no more; the
    # viewers then read nothing at all
    print(f'wall time: {t_plain:.1f} s alone, {t_live:.1f} s with {MAX_VIEWERS} idle viewers')
    assert t_live < 1.5 * t_plain + 10, (t_live, t_plain)
    m = re.search(r'live view: (\d+) viewers: (\d+) of (\d+) messages sent, (\d+) dropped', out)
    assert m, out
    viewers, sent, queued, dropped = map(int, m.groups())
    assert viewers >= MAX_VIEWERS and sent + dropped == queued and dropped > 0
    assert 'refused (at most 8 at once)' in out
    n = len(scan_messages(str(live)).messages)
    assert n == len(scan_messages(str(plain)).messages) > 40000

    # a replay of that recording as fast as it can go: the viewer reads, the replay waits
    # for it when it falls behind, and it gets every message
    port = _free_port()
    r = _start(('replay', str(live), '--live', f'127.0.0.1:{port}', '--wait', '25',
                '--rate', '1e6'))
    try:
        connect_until_up(f'ws://127.0.0.1:{port}', timeout=30)
        _, _, got = watch(f'ws://127.0.0.1:{port}', timeout=300)
        out, err = r.communicate(timeout=120)
    finally:
        r.kill()
    assert r.returncode == 0, err
    served, (sent, queued, dropped) = _served(out)
    assert served == queued == sent == n and dropped == 0 and len(got) == n

    # a viewer that reads nothing: what it lost is said, and adds up
    port = _free_port()
    r = _start(('replay', str(live), '--live', f'127.0.0.1:{port}', '--wait', '25',
                '--rate', '1e6'))
    try:
        connect_until_up(f'ws://127.0.0.1:{port}', timeout=30)
        stuck_viewer(f'ws://127.0.0.1:{port}', lambda: r.poll() is not None, timeout=300)
        out, err = r.communicate(timeout=120)
    finally:
        r.kill()
    assert r.returncode == 0, err
    served, (sent, queued, dropped) = _served(out)
    assert served == queued == n and dropped > 0 and sent + dropped == n
