"""
A live view of a run: its messages served to Foxglove or Lichtblick over WebSocket.

:class:`LiveServer` is a Foxglove WebSocket server (protocol ``foxglove.sdk.v1``, which Foxglove
and recent Lichtblick releases speak; written on the ``websockets`` package, its event loop on
a thread of its own) with one channel per recorded topic: the same topic, the same ``ros2msg``
schema and the same CDR bytes as the recording.  Everything a viewer can make it hold is
bounded:

* the viewers: at most ``max_viewers`` at once (:data:`MAX_VIEWERS` by default, the option's
  range :data:`VIEWERS_RANGE`); one more is refused in its handshake (HTTP 503);
* what a viewer sends: a message longer than :data:`MAX_RECEIVE` bytes closes its connection
  (1009), and what it sends wrong is noted on one escaped line of at most :data:`NOTE_CHARS`
  characters, :data:`NOTE_LINES` lines in all (the rest counted and said once at the end);
* what waits for a viewer: its backlog holds at most :data:`BACKLOG` messages and
  :data:`BACKLOG_BYTES` bytes; beyond that the oldest is dropped and counted, so logging a
  message never blocks the caller and a viewer that cannot keep up loses live messages and
  nothing else.  A viewer that subscribed and reads nothing costs the caller one append per
  message it subscribed to.

:meth:`LiveServer.close` sends every viewer what it can in :data:`CLOSE_TIMEOUT` s, then a
normal close (1000); :meth:`LiveServer.report` says what each viewer got and lost.

Addresses are ``[HOST:]PORT`` or ``[IPV6]:PORT`` (:func:`parse_address`; the host defaults to
127.0.0.1, so only this machine can connect unless another address is asked for).
:func:`check_free` tells, before a run starts, whether the port can be listened on.
"""

import asyncio
import collections
import http
import ipaddress
import json
import logging
import re
import socket
import struct
import sys
import threading
import time

__all__ = ['BACKLOG', 'BACKLOG_BYTES', 'CLOSE_TIMEOUT', 'DEFAULT_HOST', 'DEFAULT_PORT',
           'check_free', 'check_viewers', 'format_address', 'LiveError', 'LiveServer',
           'MAX_RECEIVE', 'MAX_VIEWERS', 'MAX_WAIT', 'NOTE_CHARS', 'NOTE_LINES',
           'parse_address', 'REPLAY_MAX_WAIT', 'servable', 'SUBPROTOCOL', 'VIEWERS_RANGE',
           'WAITING']

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
SUBPROTOCOL = 'foxglove.sdk.v1'
#: messages queued per viewer before the oldest is dropped (about 2 s of a 1 kHz run's topics)
BACKLOG = 8192
#: bytes queued per viewer before the oldest message is dropped
BACKLOG_BYTES = 16 << 20
#: the longest message a viewer may send (subscriptions are short JSON); longer closes it
MAX_RECEIVE = 64 << 10
#: viewers served at once unless asked otherwise, and the range a user may ask for
MAX_VIEWERS = 8
VIEWERS_RANGE = (1, 64)
#: lines noting what viewers sent wrong (the rest are counted), and their longest
NOTE_LINES = 20
NOTE_CHARS = 200
#: the longest a run waits for a viewer before it starts (the nodes wait 60 s for each other)
MAX_WAIT = 30.0
#: what the recorder's progress says it waits for while a run waits for a viewer
WAITING = 'a live viewer'
#: the longest a replay waits for a viewer before its first message
REPLAY_MAX_WAIT = 3600.0
#: seconds :meth:`LiveServer.close` gives the viewers to take what is queued for them
CLOSE_TIMEOUT = 1.0
#: messages (and bytes) written to a viewer's socket at one go
_BATCH, _BATCH_BYTES = 512, 1 << 20
_HEAD = struct.Struct('<BIQ')           # messageData: opcode 1, subscription id, log time
_MESSAGE_DATA = 1
_SHORT, _MEDIUM, _LONG = struct.Struct('!BB'), struct.Struct('!BBH'), struct.Struct('!BBQ')


def _frame(sid, t, data):
    """Return one WebSocket binary frame (RFC 6455, FIN, unmasked) of a messageData."""
    n = _HEAD.size + len(data)
    if n < 126:
        ws = _SHORT.pack(0x82, n)
    elif n < 65536:
        ws = _MEDIUM.pack(0x82, 126, n)
    else:
        ws = _LONG.pack(0x82, 127, n)
    return ws + _HEAD.pack(_MESSAGE_DATA, sid, t) + data


class LiveError(ValueError):
    """A live-view address that cannot be served (one line for the user)."""


def parse_address(text, option='--live'):
    """
    Return (host, port) of ``[HOST:]PORT`` or ``[IPV6]:PORT``; :class:`LiveError` otherwise.

    An IPv6 host goes in brackets (``[::1]:8765``): without them ``::1`` and ``::1:8765`` could
    each be read two ways, so they are refused.
    """
    raw = str(text).strip()
    form = f'{option} takes [HOST:]PORT (an IPv6 host in brackets: [::1]:PORT)'
    if raw.startswith('['):
        host, sep, port = raw[1:].partition(']:')
        if not sep or not host:
            raise LiveError(f'{form}, got {raw!r}')
    elif raw.count(':') > 1:
        raise LiveError(f'{form}, got {raw!r}')
    else:
        host, sep, port = raw.rpartition(':')
        if not sep:
            host, port = DEFAULT_HOST, raw
        elif not host:
            raise LiveError(f'{form}, got {raw!r}')
    if not re.fullmatch(r'[0-9]{1,5}', port):   # int() takes '1_8706', ' 1', other digits
        raise LiveError(f'{form}, got {raw!r}')
    p = int(port)
    if not 1 <= p <= 65535:
        raise LiveError(f'{option} port must be 1..65535, got {p}')
    if host != 'localhost':
        try:
            ip = ipaddress.ip_address(host)
        except ValueError:
            raise LiveError(f'{option} host must be an IP address or localhost, got '
                            f'{host!r}') from None
        if raw.startswith('[') != (ip.version == 6):
            raise LiveError(f'{form}, got {raw!r}')
        if ip.version == 6 and ip.ipv4_mapped is not None:
            raise LiveError(f'{option}: {host} is an IPv4 address written as IPv6; give '
                            f'{ip.ipv4_mapped}:{p}')
    return host, p


def format_address(host, port):
    """Return ``HOST:PORT``, an IPv6 host in brackets (what :func:`parse_address` reads)."""
    return f'[{host}]:{port}' if ':' in host else f'{host}:{port}'


def check_free(host, port):
    """Raise :class:`LiveError` unless ``host:port`` can be listened on now."""
    family = socket.AF_INET6 if ':' in host else socket.AF_INET
    try:
        s = socket.socket(family, socket.SOCK_STREAM)
    except OSError as e:
        raise LiveError(f'--live {format_address(host, port)}: cannot listen there '
                        f'({e.strerror or e})') from None
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))
    except OSError as e:
        why = 'in use' if e.errno == 98 else (e.strerror or str(e))
        raise LiveError(f'--live {format_address(host, port)}: cannot listen there '
                        f'({why})') from None
    finally:
        s.close()


def servable(text):
    """Return (host, port) of ``[HOST:]PORT`` once it is known free to listen on."""
    host, port = parse_address(text)
    check_free(host, port)
    return host, port


def check_viewers(n, option='--live-viewers'):
    """Return ``n`` as the number of viewers served at once; :class:`LiveError` if not one."""
    lo, hi = VIEWERS_RANGE
    if isinstance(n, bool) or not isinstance(n, int) or not lo <= n <= hi:
        raise LiveError(f'{option} must be a whole number {lo}..{hi}, got {n!r}')
    return n


def escaped(text, limit=NOTE_CHARS):
    """Return ``text`` on one line, escaped as Python writes a string, at most ``limit`` long."""
    r = repr(text)
    return r if len(r) <= limit else r[:limit - 5] + '...' + r[-2:]


class _Viewer:
    """One connection: its subscriptions, its bounded backlog and its counts."""

    def __init__(self, ws, loop, number):
        self.ws, self.loop, self.number = ws, loop, number
        self.peer = ws.remote_address[:2] if ws.remote_address else ('?', 0)
        self.lock = threading.Lock()
        self.queue = collections.deque()
        self.bytes = 0
        self.control = collections.deque()      # JSON operations, sent before messages
        self.wake = asyncio.Event()
        self.waiting = False
        self.closing = False
        self.subs = {}                          # subscription id -> channel id
        self.queued = self.sent = self.dropped = 0
        self.reported_drops = 0
        self.clean_close = None
        self.task = None

    def push(self, item, size):
        """Queue one message (any thread); drop the oldest beyond the bounds."""
        with self.lock:
            if self.closing:
                return
            self.queued += 1
            q = self.queue
            q.append(item)
            self.bytes += size
            while len(q) > BACKLOG or self.bytes > BACKLOG_BYTES:
                old = q.popleft()
                self.bytes -= len(old[2])
                self.dropped += 1
            wake, self.waiting = self.waiting, False
        if wake:
            self.loop.call_soon_threadsafe(self.wake.set)

    def say(self, op):
        """Queue one JSON operation for this viewer (the server's thread)."""
        self.control.append(json.dumps(op, separators=(',', ':')))
        self.wake.set()

    def take(self):
        """Return up to a batch of queued messages (under the lock)."""
        out, size = [], 0
        with self.lock:
            q = self.queue
            while q and len(out) < _BATCH and size < _BATCH_BYTES:
                item = q.popleft()
                size += len(item[2])
                out.append(item)
            self.bytes -= size
            if not out and not self.control:
                self.wake.clear()
                self.waiting = True
        return out

    def end(self):
        """Stop queueing; what is still queued is dropped (counted)."""
        with self.lock:
            self.closing = True
            self.dropped += len(self.queue)
            self.queue.clear()
            self.bytes = 0

    def summary(self):
        """Return this viewer's counts (dict)."""
        return {'viewer': self.number, 'peer': format_address(*self.peer),
                'messages': self.queued, 'sent': self.sent, 'dropped': self.dropped,
                'closed_normally': bool(self.clean_close)}


class LiveServer:
    """
    A Foxglove WebSocket server for one run or one recording.

    Parameters
    ----------
    host, port : str, int
        Where to listen (:func:`parse_address`); port 0 takes a free one (:attr:`port`).
    name : str
        The server's name as viewers show it.
    wait : float
        Seconds from now that :meth:`viewer_or_timeout` waits for a viewer (0: not at all).
    max_viewers : int
        Viewers served at once (:func:`check_viewers`); one more is refused.
    note : callable
        Takes one line about the viewers (default: to stderr, prefixed ``name: live view:``).
        Every line it gets is already escaped and bounded.

    """

    def __init__(self, host, port, name='hybrid', wait=0.0, max_viewers=MAX_VIEWERS,
                 note=None):
        import websockets.asyncio.server as wss
        self.max_viewers = check_viewers(max_viewers, 'max_viewers')
        self.name = str(name)
        self._note_out = note or self._stderr
        self.host = host
        self.channels = {}                      # topic -> advertised channel (dict)
        self._routes = {}                       # channel id -> ((viewer, sid), ...)
        self.viewers = set()                    # the server's thread only
        self.watching = ()                      # a snapshot of them for any thread
        self.finished = collections.deque(maxlen=VIEWERS_RANGE[1])  # the latest, in full
        self._totals = collections.Counter()    # every viewer that has gone, summed
        self.subscribed = threading.Event()
        self.refused = self.invalid = self.notes = 0
        self.logged = 0
        self._count = 0
        self._closed = False
        self.wait_until = time.monotonic() + float(wait)
        self.loop = asyncio.new_event_loop()
        quiet = logging.getLogger('hybrid_common.live.websockets')
        quiet.addHandler(logging.NullHandler())
        quiet.propagate = False

        async def start():
            return await wss.serve(self._viewer, host, port, subprotocols=[SUBPROTOCOL],
                                   process_request=self._admit, compression=None,
                                   max_size=MAX_RECEIVE, max_queue=4, close_timeout=None,
                                   ping_interval=20, ping_timeout=20, open_timeout=10,
                                   server_header=None, logger=quiet)
        self.thread = threading.Thread(target=self._run, name='live-server', daemon=True)
        self.thread.start()
        try:
            self.server = asyncio.run_coroutine_threadsafe(start(), self.loop).result(30)
        except Exception as e:          # bind errors, an address of another family
            self.loop.call_soon_threadsafe(self.loop.stop)
            why = getattr(e, 'strerror', None) or str(e)
            raise LiveError(f'--live {format_address(host, port)}: cannot listen there '
                            f'({"in use" if getattr(e, "errno", 0) == 98 else why})') from None

    def _run(self):
        """Run the event loop until :meth:`close`, then end every task it still has."""
        loop = self.loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_forever()
            tasks = asyncio.all_tasks(loop)
            for t in tasks:
                t.cancel()
            loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))
        finally:
            loop.close()

    @property
    def port(self):
        """Return the port the server listens on."""
        return self.server.sockets[0].getsockname()[1]

    def _stderr(self, line):
        print(f'{self.name}: live view: {line}', file=sys.stderr, flush=True)

    def note(self, line):
        """Say one line about the viewers (at most :data:`NOTE_LINES`; the rest are counted)."""
        self.notes += 1
        if self.notes <= NOTE_LINES:
            self._note_out(line)
        if self.notes == NOTE_LINES:
            self._note_out(f'further notes about viewers are counted, not shown (the first '
                           f'{NOTE_LINES} are above)')

    def add_channel(self, topic, schema_name, schema_text):
        """Advertise ``topic`` with its ROS 2 message definition (CDR messages)."""
        if topic in self.channels:
            return
        data = schema_text if isinstance(schema_text, str) else bytes(schema_text).decode()
        ch = {'id': len(self.channels) + 1, 'topic': topic, 'encoding': 'cdr',
              'schemaName': schema_name, 'schemaEncoding': 'ros2msg', 'schema': data}
        self.channels[topic] = ch
        self._routes[ch['id']] = ()

        def tell():
            for v in self.viewers:
                v.say({'op': 'advertise', 'channels': [ch]})
        self.loop.call_soon_threadsafe(tell)

    def log(self, topic, data, log_time_ns):
        """Queue one message's CDR bytes for every viewer subscribed to ``topic`` (no wait)."""
        ch = self.channels.get(topic)
        if ch is None:
            return
        self.logged += 1
        routes = self._routes[ch['id']]
        if routes:
            data = bytes(data)
            t = int(log_time_ns)
            for v, sid in routes:
                v.push((sid, t, data), len(data))

    def viewer_or_timeout(self):
        """Tell whether a viewer has subscribed or the wait given at start is over."""
        return self.subscribed.is_set() or time.monotonic() >= self.wait_until

    def wait_for_viewer(self, timeout):
        """Wait up to ``timeout`` s for a viewer to subscribe; True if one did."""
        return self.subscribed.wait(timeout)

    def backlog(self):
        """Return the most messages waiting now for any one viewer."""
        return max((len(v.queue) for v in self.watching), default=0)

    # -- the server's thread ----------------------------------------------------------------

    def _admit(self, connection, request):
        if self._closed:
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                      'the run has ended\n')
        if len(self.viewers) >= self.max_viewers:
            self.refused += 1
            self.note(f'refused a viewer from {self._peer(connection)}: {self.max_viewers} '
                      'viewers are watching already')
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE,
                                      f'at most {self.max_viewers} viewers at once\n')
        return None

    @staticmethod
    def _peer(ws):
        a = ws.remote_address
        return format_address(*a[:2]) if a else '?'

    async def _viewer(self, ws):
        if len(self.viewers) >= self.max_viewers or self._closed:
            self.refused += 1
            await ws.close(1013, 'too many viewers')
            return
        self._count += 1
        v = _Viewer(ws, self.loop, self._count)
        self.viewers.add(v)
        self.watching = tuple(self.viewers)
        v.say({'op': 'serverInfo', 'name': self.name, 'capabilities': [],
               'metadata': {}, 'sessionId': str(time.time_ns())})
        v.say({'op': 'advertise', 'channels': list(self.channels.values())})
        v.task = asyncio.create_task(self._send(v))
        try:
            async for msg in ws:
                self._on_message(v, msg)
        except Exception as e:                   # closed abnormally, or a message too long
            if getattr(getattr(e, 'sent', None), 'code', None) == 1009:
                self.note(f'closed viewer {v.number} ({self._peer(ws)}): it sent a message '
                          f'longer than {MAX_RECEIVE} bytes')
        finally:
            self._unsubscribe(v, list(v.subs))
            self.viewers.discard(v)
            self.watching = tuple(self.viewers)
            if not self._closed:
                v.end()
                v.task.cancel()
                v.clean_close = ws.close_code in (1000, 1001)
                self._gone(v)

    def _on_message(self, v, msg):
        if isinstance(msg, bytes):
            self._invalid(v, f'a binary message (opcode {msg[0] if msg else None})')
            return
        try:
            d = json.loads(msg)
            op = d['op']
            if op == 'subscribe':
                self._subscribe(v, [(int(s['id']), int(s['channelId']))
                                    for s in d['subscriptions']])
            elif op == 'unsubscribe':
                self._unsubscribe(v, [int(s) for s in d['subscriptionIds']])
            else:
                self._invalid(v, f'an operation this server does not offer: {escaped(op, 80)}')
        except (ValueError, KeyError, TypeError, OverflowError, RecursionError):
            self._invalid(v, f'a message that is not a valid operation: {escaped(msg)}')

    def _invalid(self, v, what):
        self.invalid += 1
        self.note(f'viewer {v.number} ({self._peer(v.ws)}) sent {what}')

    def _subscribe(self, v, pairs):
        ids = {c['id'] for c in self.channels.values()}
        for sid, cid in pairs:
            if cid not in ids or sid in v.subs or cid in v.subs.values():
                v.say({'op': 'status', 'level': 1,
                       'message': f'subscription {sid} to channel {cid} ignored'})
                continue
            v.subs[sid] = cid
            self._routes[cid] = self._routes[cid] + ((v, sid),)
            self.subscribed.set()

    def _unsubscribe(self, v, sids):
        for sid in sids:
            cid = v.subs.pop(sid, None)
            if cid is not None:
                self._routes[cid] = tuple(r for r in self._routes[cid] if r[0] is not v)

    async def _send(self, v):
        ws = v.ws
        try:
            while True:
                while v.control:
                    await ws.send(v.control.popleft())
                batch = v.take()
                if not batch:
                    if v.closing:
                        return
                    await v.wake.wait()
                    continue
                if v.dropped > v.reported_drops:
                    v.reported_drops = v.dropped
                    await ws.send(json.dumps({
                        'op': 'status', 'level': 1,
                        'message': f'{v.dropped} messages dropped so far: this viewer falls '
                                   'behind'}))
                # the batch framed here (binary frames, unmasked as a server's are) and
                # written at one go under websockets' flow control: what is handed to the
                # connection counts as sent
                async with ws.send_context():
                    ws.transport.write(b''.join([_frame(*m) for m in batch]))
                    v.sent += len(batch)
        except Exception:                        # the connection closed under it
            v.end()

    async def _shutdown(self, timeout):
        self._closed = True
        self.server.close(close_connections=False)
        viewers = list(self.viewers)
        for v in viewers:
            with v.lock:
                v.closing = True
                v.waiting = False
            v.wake.set()
        senders = [v.task for v in viewers]
        if senders:
            await asyncio.wait(senders, timeout=timeout)
        for v in viewers:
            v.end()
        for t in senders:
            t.cancel()

        end = time.monotonic() + timeout

        async def bye(v):
            ws = v.ws
            try:
                await asyncio.wait_for(ws.close(1000, 'the end'),
                                       max(0.0, end - time.monotonic()))
            except Exception:
                pass
            # 1000 sent: whether or not the viewer answered in time, the connection ends
            # the normal way once it has read what is queued for it (FIN after the data)
            v.clean_close = ws.close_code == 1000 or ws.protocol.close_sent is not None
            if ws.close_code is None:
                ws.transport.close()
        if viewers:
            await asyncio.wait([asyncio.create_task(bye(v)) for v in viewers],
                               timeout=timeout + 0.1)
            while (time.monotonic() < end
                   and any(v.ws.transport.get_write_buffer_size() for v in viewers)):
                await asyncio.sleep(0.02)
        for v in viewers:
            self._gone(v)
        self.viewers.clear()
        self.watching = ()

    def _gone(self, v):
        self.finished.append(v)
        self._totals.update(messages=v.queued, sent=v.sent, dropped=v.dropped,
                            cut=0 if v.clean_close else 1)

    def close(self, timeout=CLOSE_TIMEOUT):
        """
        Stop serving: what is queued is sent for at most ``timeout`` s, then a normal close.

        Every viewer gets a close frame (1000) after what was sent to it; the close handshake
        and the last writes get another ``timeout`` s.  What was still queued after the first
        wait is counted as dropped.  Returns True when every viewer was sent its close frame.
        The server's thread is a daemon: the process exits whatever a viewer does.
        """
        if self._closed:
            return True
        fut = asyncio.run_coroutine_threadsafe(self._shutdown(timeout), self.loop)
        try:
            fut.result(2 * timeout + 2.0)
        except Exception:
            pass
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(2.0)
        return not self._totals['cut']

    def report(self):
        """Return what the viewers got: counts in all and per viewer (dict, JSON-ready)."""
        now = [v.summary() for v in self.watching]
        total = collections.Counter(self._totals)
        for v in now:
            total.update(messages=v['messages'], sent=v['sent'], dropped=v['dropped'])
        views = sorted([v.summary() for v in self.finished] + now, key=lambda v: v['viewer'])
        return {'logged': self.logged, 'viewers': self._count, 'refused': self.refused,
                'invalid': self.invalid, 'notes': self.notes, 'sent': total['sent'],
                'dropped': total['dropped'], 'messages': total['messages'],
                'not_closed_normally': total['cut'], 'each': views[-VIEWERS_RANGE[1]:]}

    def summary_line(self):
        """Return one line: how many viewers watched and what they got and lost."""
        r = self.report()
        if not r['viewers']:
            line = 'no viewer watched'
        elif r['viewers'] > len(r['each']) or r['viewers'] > 4:
            line = (f"{r['viewers']} viewers: {r['sent']} of {r['messages']} messages sent"
                    + (f", {r['dropped']} dropped (they fell behind)" if r['dropped'] else ''))
        else:
            parts = []
            for v in r['each']:
                lost = f", {v['dropped']} dropped (it fell behind)" if v['dropped'] else ''
                parts.append(f"viewer {v['viewer']}: {v['sent']} of {v['messages']} sent"
                             + lost)
            line = f"{r['viewers']} viewer{'s' if r['viewers'] != 1 else ''} (" \
                + '; '.join(parts) + ')'
        if r['refused']:
            line += f", {r['refused']} refused (at most {self.max_viewers} at once)"
        if r['notes'] > NOTE_LINES:
            line += f", {r['notes']} notes about viewers ({NOTE_LINES} shown)"
        return line
