"""
A Foxglove WebSocket client of our own (the ``websockets`` package, not the SDK's code).

It speaks the protocol as a viewer does: the subprotocol the server offers, the JSON
``serverInfo`` and ``advertise`` operations, ``subscribe`` with ids of its choosing, and the
binary ``messageData`` frames (opcode 1, subscription id u32 LE, log time u64 LE, payload).
"""

import asyncio
import json
import struct
import time

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 1


async def _session(url, until, timeout):
    import websockets
    got, channels, info = [], {}, None
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], proxy=None,
                                  max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        end = time.monotonic() + timeout
        subscribed = {}
        while time.monotonic() < end and not until(got, channels):
            try:
                m = await asyncio.wait_for(ws.recv(), max(0.05, end - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(m, str):
                d = json.loads(m)
                if d['op'] == 'serverInfo':
                    info = d
                elif d['op'] == 'advertise':
                    new = []
                    for c in d['channels']:
                        channels[c['id']] = c
                        sid = len(subscribed) + 1
                        subscribed[sid] = c['id']
                        new.append({'id': sid, 'channelId': c['id']})
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': new}))
            elif m and m[0] == MESSAGE_DATA:
                sid, t = struct.unpack_from('<IQ', m, 1)
                got.append((channels[subscribed[sid]]['topic'], t, bytes(m[13:])))
    return info, channels, got


def watch(url, until=lambda got, channels: False, timeout=30.0):
    """Connect, subscribe to every channel; return (serverInfo, channels by id, messages)."""
    return asyncio.run(_session(url, until, timeout))


def connect_until_up(url, timeout=30.0):
    """Wait until a server accepts WebSocket connections at ``url`` (deadline loop)."""
    import websockets

    async def probe():
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL], proxy=None):
            return True
    end = time.monotonic() + timeout
    while True:
        try:
            return asyncio.run(probe())
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)


def stuck_viewer(url, stop, timeout=30.0):
    """
    Subscribe to every channel, then read nothing until ``stop()`` is true; return the count.

    The client's queue holds one frame, so the connection stops being read at once and the
    server's per-viewer backlog fills: a viewer that is stuck.  Once ``stop()`` it drains what
    is left and returns how many message frames it got.
    """
    from websockets.sync.client import connect
    n = 0
    with connect(url, subprotocols=[SUBPROTOCOL], proxy=None, max_queue=1,
                 max_size=None) as ws:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            d = json.loads(ws.recv(timeout=timeout))
            if d['op'] == 'advertise':
                subs = [{'id': k + 1, 'channelId': c['id']} for k, c in enumerate(d['channels'])]
                ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
                break
        while not stop():
            time.sleep(0.05)
        try:
            while True:
                m = ws.recv(timeout=2.0)
                if isinstance(m, bytes) and m and m[0] == MESSAGE_DATA:
                    n += 1
        except (TimeoutError, Exception):
            pass
    return n
