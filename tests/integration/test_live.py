"""
The live view (issue 26): a real WebSocket client of our own watches runs and recordings.

The client (``tests/support/wsclient.py``, the ``websockets`` package) connects with the
subprotocol the server offers, takes every advertised channel with its schema, subscribes,
and decodes the binary message frames.  A lockstep run with ``--live`` must deliver every
recorded message, byte for byte and at its log time, on channels whose schemas are the
recording's; its loop must be bit-identical to the same run without ``--live``.  ``hybrid
replay FILE --live`` must serve every recorded message without importing ROS.  A port in use
and a bad address are one line and exit 2 before anything starts.
"""

import os
import socket
import subprocess
import sys

from hybrid_tools.recording import read_recording, scan_messages
import numpy as np
import pytest
from wsclient import connect_until_up, watch

pytestmark = pytest.mark.usefixtures('nodes')

RUN = ('run', '-N', '20', '--mq', '-1', '--cycles', '3', '--fine-steps', '5')


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _recorded(path):
    return sorted((m.topic, m.log_time, bytes(m.data)) for m in scan_messages(path).messages)


def _schemas(path):
    return {m.topic: (m.schema.name, bytes(m.schema.data).decode())
            for m in scan_messages(path).messages}


def _start(args, env=None):
    from paths import REPO
    return subprocess.Popen([sys.executable, '-m', 'hybrid_tools', *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _watched(args, port, env=None):
    """Start ``hybrid ARGS``, watch its live server to the end; (process, watch(), stdout)."""
    p = _start(args, env=env)
    try:
        connect_until_up(f'ws://127.0.0.1:{port}', timeout=30)
        seen = watch(f'ws://127.0.0.1:{port}', timeout=60)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0, err
    return p, seen, out


def _check_channels(channels, path):
    want = _schemas(path)
    seen = {c['topic']: c for c in channels.values()}
    assert set(want) <= set(seen)
    for topic, (name, text) in want.items():
        c = seen[topic]
        assert (c['encoding'], c['schemaName'], c['schemaEncoding']) == ('cdr', name, 'ros2msg')
        assert c['schema'] == text


def test_a_viewer_of_a_live_run_gets_every_recorded_message(tmp_path, cli):
    port = _free_port()
    live = tmp_path / 'live.mcap'
    p, (info, channels, got), out = _watched(
        RUN + ('--out', str(live), '--live', f'127.0.0.1:{port}', '--live-wait', '25'), port)
    assert f'live view: ws://127.0.0.1:{port}' in out
    assert info['op'] == 'serverInfo'
    _check_channels(channels, str(live))
    rec = _recorded(str(live))
    assert len(rec) > 400 and sorted(got) == rec
    # every series of the layout whose topic this run has draws (it has no guard)
    from hybrid_tools.layout import layout_preview
    png = tmp_path / 'layout.png'
    assert layout_preview(read_recording(str(live)), str(png)) == 6 and png.stat().st_size
    # the loop it ran is the one without a viewer, to the bit (all but the receipt times)
    plain = tmp_path / 'plain.mcap'
    q = cli(*RUN, '--out', str(plain), timeout=120)
    assert q.returncode == 0, q.stderr
    a, b = read_recording(str(live)), read_recording(str(plain))
    for part in ('output', 'state', 'applied'):
        x, y = getattr(a, part), getattr(b, part)
        for k in x:
            if k != 'log_time':
                assert np.array_equal(x[k], y[k]), (part, k)


def test_replay_serves_a_recording_without_ros(tmp_path, cli):
    rec = tmp_path / 'r.mcap'
    assert cli(*RUN, '--out', str(rec), timeout=120).returncode == 0
    # rclpy made unimportable: the live replay must not need it
    fake = tmp_path / 'noros'
    (fake / 'rclpy').mkdir(parents=True)
    (fake / 'rclpy' / '__init__.py').write_text("raise ImportError('no ROS here')\n")
    env = dict(os.environ, PYTHONPATH=f'{fake}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    port = _free_port()
    p, (info, channels, got), out = _watched(
        ('replay', str(rec), '--live', f'127.0.0.1:{port}', '--wait', '25', '--rate', '20'),
        port, env=env)
    want = _recorded(str(rec))
    assert f'served {len(want)} messages' in out
    _check_channels(channels, str(rec))
    assert sorted(got) == want


@pytest.mark.parametrize('address,needle', [('in-use', 'cannot listen there (in use)'),
                                            ('300.1.2.3:8765', 'must be an IP address'),
                                            ('127.0.0.1:x', 'takes [HOST:]PORT'),
                                            ('70000', 'port must be 1..65535')])
def test_a_live_address_that_cannot_be_served_is_one_line(tmp_path, cli, address, needle):
    rec = tmp_path / 'r.mcap'
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen()
        if address == 'in-use':
            address = f'127.0.0.1:{busy.getsockname()[1]}'
        out = tmp_path / 'never.mcap'
        p = cli(*RUN, '--out', str(out), '--live', address, timeout=60)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()
        rec.write_bytes(b'')                 # replay checks the address before the file
        r = cli('replay', str(rec), '--live', address, timeout=60)
        assert r.returncode == 2 and needle in r.stderr, r.stderr


def test_a_stuck_viewer_loses_live_messages_never_recorded_ones(tmp_path):
    from wsclient import stuck_viewer
    port = _free_port()
    out = tmp_path / 'stuck.mcap'
    # 40 cycles of 20 samples, 50 states each: 40 000 state messages, far beyond the
    # viewer's backlog and the socket's buffers
    p = _start(('run', '-N', '20', '--mq', '-1', '--cycles', '40', '--fine-steps', '50',
                '--out', str(out), '--live', f'127.0.0.1:{port}', '--live-wait', '25'))
    try:
        connect_until_up(f'ws://127.0.0.1:{port}', timeout=30)
        got = stuck_viewer(f'ws://127.0.0.1:{port}', stop=lambda: p.poll() is not None,
                           timeout=240)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0, err          # the run verified its recording: nothing lost
    recorded = len(scan_messages(str(out)).messages)
    assert recorded > 40000 and got < recorded
