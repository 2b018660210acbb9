"""
The live server's bounds (issue 32, items 8, 15, 16 and 17), driven in this process.

A viewer of our own (the ``websockets`` client, ``tests/support/wsclient.py`` and the sessions
below) watches a :class:`~hybrid_common.live.LiveServer` on 127.0.0.1.  What is checked is
counted independently on both sides: the messages the test logs, the frames the viewer
decodes, the close code the viewer reads.  The server must say every message it dropped
(what was logged = what was sent + what was dropped, and a viewer that read to the end got
exactly what was sent), close the normal way (1000, with a close frame), refuse a viewer
beyond its bound, keep what a viewer sends it from reaching the terminal raw or in full, and
keep what waits for one viewer within its bounds.
"""

import asyncio
import json
import struct
import threading
import time

from hybrid_common import live
from hybrid_common.live import (BACKLOG, BACKLOG_BYTES, check_viewers, format_address,
                                LiveError, LiveServer, MAX_RECEIVE, NOTE_CHARS, NOTE_LINES,
                                parse_address)
import pytest
from wsclient import stuck_viewer, SUBPROTOCOL

SCHEMA = 'string data\n'


def _payload(i, size=16):
    """Return a payload that carries its index (the test decodes it)."""
    return struct.pack('<I', i) + b'x' * (size - 4)


def _server(**kw):
    notes = []
    s = LiveServer('127.0.0.1', 0, note=notes.append, **kw)
    s.add_channel('/a', 'std_msgs/msg/String', SCHEMA)
    return s, notes


async def _read_all(url, out, subscribe=True, pause=None):
    """Read every frame to the end; note the messages' indices and the close frame's code."""
    import websockets
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], proxy=None,
                                  max_size=None) as ws:
        out['ws'] = ws
        try:
            while True:
                m = await ws.recv()
                if isinstance(m, str):
                    d = json.loads(m)
                    if d['op'] == 'advertise' and subscribe:
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': 7, 'channelId': c['id']} for c in d['channels']]}))
                    out.setdefault('ops', []).append(d['op'])
                elif m[0] == 1:
                    sid, t = struct.unpack_from('<IQ', m, 1)
                    assert sid == 7
                    out.setdefault('got', []).append((t, struct.unpack_from('<I', m, 13)[0]))
                    if pause is not None:
                        await asyncio.sleep(pause)
        except websockets.ConnectionClosed as e:
            out['code'] = e.rcvd.code if e.rcvd is not None else None
            out['reason'] = e.rcvd.reason if e.rcvd is not None else None


def _viewer(url, **kw):
    out = {}
    th = threading.Thread(target=lambda: asyncio.run(_read_all(url, out, **kw)), daemon=True)
    th.start()
    return th, out


def test_a_viewer_that_keeps_up_gets_every_message_then_a_normal_close():
    s, _ = _server()
    url = f'ws://127.0.0.1:{s.port}'
    th, out = _viewer(url)
    assert s.wait_for_viewer(10)
    n = 3000
    for i in range(n):
        s.log('/a', _payload(i), 1000 + i)
        if i % 100 == 99:
            time.sleep(0.005)          # a pace the viewer keeps up with
    assert s.close()
    th.join(10)
    assert out['code'] == 1000          # a close frame with its status (not 1005 or 1006)
    assert out['got'] == [(1000 + i, i) for i in range(n)]
    r = s.report()
    assert (r['logged'], r['messages'], r['sent'], r['dropped']) == (n, n, n, 0)
    assert r['viewers'] == 1 and r['not_closed_normally'] == 0
    assert 'dropped' not in s.summary_line() and f'{n} of {n} sent' in s.summary_line()


def test_every_dropped_message_is_counted_and_said():
    s, _ = _server()
    url = f'ws://127.0.0.1:{s.port}'
    n = 4 * BACKLOG
    got = []
    # it subscribes and reads nothing until the server has dropped; then it reads to the end
    th = threading.Thread(target=lambda: got.append(stuck_viewer(
        url, stop=lambda: s.report()['dropped'] > 0, timeout=60)), daemon=True)
    th.start()
    assert s.wait_for_viewer(10)
    for i in range(n):
        s.log('/a', _payload(i, 200), i)
    s.close(timeout=3.0)
    th.join(30)
    r = s.report()
    v, = r['each']
    assert r['dropped'] > 0 and r['sent'] + r['dropped'] == n == r['logged']
    assert got == [v['sent']]           # what it read is what the server says it sent
    line = s.summary_line()
    assert f"{v['sent']} of {n} sent, {v['dropped']} dropped" in line, line


def test_the_viewers_are_bounded():
    import websockets
    from websockets.sync.client import connect
    s, notes = _server(max_viewers=2)
    url = f'ws://127.0.0.1:{s.port}'
    with connect(url, subprotocols=[SUBPROTOCOL], proxy=None):
        with connect(url, subprotocols=[SUBPROTOCOL], proxy=None):
            with pytest.raises(websockets.InvalidStatus) as e:
                connect(url, subprotocols=[SUBPROTOCOL], proxy=None)
            assert e.value.response.status_code == 503
        end = time.monotonic() + 5
        while len(s.watching) > 1 and time.monotonic() < end:
            time.sleep(0.01)
        with connect(url, subprotocols=[SUBPROTOCOL], proxy=None):  # a place is free again
            pass
    s.close()
    r = s.report()
    assert r['refused'] == 1 and r['viewers'] == 3
    assert 'refused' in notes[0] and '2 viewers' in notes[0]
    assert '1 refused (at most 2 at once)' in s.summary_line()


@pytest.mark.parametrize('bad', [0, -1, 65, 2 ** 53 + 1, True, 2.5, '3', None])
def test_the_viewer_bound_is_checked_hard(bad):
    with pytest.raises(LiveError, match='--live-viewers must be a whole number 1..64'):
        check_viewers(bad)
    assert check_viewers(1) == 1 and check_viewers(64) == 64


@pytest.mark.parametrize('cmd', [('run', '--mq', '-1', '-N', '20', '--out', 'never.mcap'),
                                 ('replay', 'never.mcap')])
@pytest.mark.parametrize('value', ['0', '65', '-3'])
def test_live_viewers_out_of_range_is_one_line(hybrid_main, tmp_path, cmd, value):
    cmd = tuple(str(tmp_path / c) if c.endswith('.mcap') else c for c in cmd)
    # port 1 is never free to a test: the bound is checked first or with the address, and
    # either way it is one line, exit 2 and no file
    p = hybrid_main(*cmd, '--live', '127.0.0.1:1', '--live-viewers', value)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith('hybrid: error:')
    assert not list(tmp_path.iterdir())
    p = hybrid_main(*cmd, '--live-viewers', '3')
    assert p.returncode == 2 and '--live-viewers is for --live' in p.stderr


def _send_raw(url, messages):
    from websockets.sync.client import connect
    with connect(url, subprotocols=[SUBPROTOCOL], proxy=None, max_size=None) as ws:
        for m in messages:
            ws.send(m)
        time.sleep(0.3)


def test_what_a_viewer_sends_wrong_is_noted_escaped_and_bounded():
    s, notes = _server()
    url = f'ws://127.0.0.1:{s.port}'
    fake = 'x\n\x1b[31mhybrid: error: fake\x1b[0m\r'
    junk = [json.dumps({'op': fake + 'A' * 60000})] * 30 + ['{bad' + fake] * 20 + [b'\x07z']
    _send_raw(url, junk)
    s.close()
    r = s.report()
    assert r['invalid'] == len(junk) and r['notes'] == len(junk)
    assert len(notes) == NOTE_LINES + 1          # the first NOTE_LINES and one 'counted'
    for line in notes:
        assert len(line) <= NOTE_CHARS + 100
        assert not any(ch in line for ch in '\n\r\x1b'), repr(line)
    assert '\\x1b[31mhybrid: error: fake' in notes[0]        # escaped, as repr writes it
    assert f'{len(junk)} notes about viewers ({NOTE_LINES} shown)' in s.summary_line()


def test_notes_reach_stderr_on_one_line_each(capfd):
    s = LiveServer('127.0.0.1', 0, name='hybrid replay r.mcap')
    url = f'ws://127.0.0.1:{s.port}'
    _send_raw(url, [json.dumps({'op': 'x\nhybrid: error: fake\x1b[0m'})])
    s.close()
    err = capfd.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('hybrid replay r.mcap: live view: viewer 1')
    assert '\x1b' not in err and not any(ln.startswith('hybrid: error') for ln in lines)


def test_a_message_longer_than_the_bound_closes_its_viewer():
    import websockets
    from websockets.sync.client import connect
    s, notes = _server()
    url = f'ws://127.0.0.1:{s.port}'
    with connect(url, subprotocols=[SUBPROTOCOL], proxy=None) as ws:
        ws.send('{"op": "subscribe", "subscriptions": []' + ' ' * MAX_RECEIVE + '}')
        with pytest.raises(websockets.ConnectionClosed) as e:
            while True:
                ws.recv(timeout=5)
    assert e.value.rcvd.code == 1009
    s.close()
    assert any(f'longer than {MAX_RECEIVE} bytes' in n for n in notes), notes


def test_what_waits_for_a_stuck_viewer_is_bounded_and_logging_stays_cheap():
    s, _ = _server(max_viewers=live.MAX_VIEWERS)
    url = f'ws://127.0.0.1:{s.port}'
    stop = threading.Event()
    ths = [threading.Thread(target=stuck_viewer, args=(url, stop.is_set, 60), daemon=True)
           for _ in range(live.MAX_VIEWERS)]
    for th in ths:
        th.start()
    end = time.monotonic() + 20
    while (sum(len(v.subs) for v in s.watching) < live.MAX_VIEWERS
           and time.monotonic() < end):
        time.sleep(0.02)
    # 4 KiB messages: the byte bound binds before the count bound
    data = b'y' * 4096
    n = 2 * BACKLOG_BYTES // len(data)
    t0 = time.perf_counter()
    for i in range(n):
        s.log('/a', data, i)
    per = (time.perf_counter() - t0) / n
    for v in s.watching:
        assert len(v.queue) <= BACKLOG and v.bytes <= BACKLOG_BYTES
    stop.set()
    s.close(timeout=0.2)
    r = s.report()
    assert r['viewers'] == live.MAX_VIEWERS and r['dropped'] > 0
    assert r['sent'] + r['dropped'] == n * live.MAX_VIEWERS
    # every stuck viewer costs the caller one append: well under the recorder's own work per
    # message (an MCAP write, tens of microseconds)
    assert per < 200e-6, per


def test_an_ipv6_host_goes_in_brackets():
    assert parse_address('[::1]:8765') == ('::1', 8765)
    assert parse_address('[fe80::1]:1') == ('fe80::1', 1)
    assert format_address('::1', 8765) == '[::1]:8765'
    assert parse_address(format_address('::1', 99)) == ('::1', 99)
    assert parse_address('127.0.0.1:80') == ('127.0.0.1', 80)
    assert parse_address('8000') == ('127.0.0.1', 8000)
    for bad in ('::1', '::1:8765', '[::1]', '[127.0.0.1]:80', '[]:80', ':80', '[::1]80'):
        with pytest.raises(LiveError) as e:
            parse_address(bad)
        assert 'brackets' in str(e.value) and repr(bad) in str(e.value), str(e.value)


def test_live_ipv6_without_brackets_is_one_clear_line(hybrid_main, tmp_path):
    out = tmp_path / 'never.mcap'
    p = hybrid_main('run', '--mq', '-1', '-N', '20', '--out', out, '--live', '::1')
    assert p.returncode == 2 and "brackets: [::1]:PORT), got '::1'" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize('args,needle', [
    (('--live', '127.0.0.1:1', '--wait', '1e308'), '--wait must be 0 .. 3600 s'),
    (('--wait', 'inf'), '--wait must be 0 .. 3600 s'),
    (('--live', '127.0.0.1:1', '--rate', '1e-300'), '--rate must be 0.001 .. 1e+06'),
    (('--rate', '1e308'), '--rate must be 0.001 .. 1e+06'),
    (('--rate', 'nan'), '--rate must be'),
    (('--rate', '0'), '--rate must be'),
])
def test_replay_wait_and_rate_are_bounded(hybrid_main, tmp_path, args, needle):
    f = tmp_path / 'r.mcap'
    f.write_bytes(b'')
    p = hybrid_main('replay', f, *args)
    assert p.returncode == 2 and needle in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert sorted(x.name for x in tmp_path.iterdir()) == ['r.mcap']
