"""
A live view of a run: its messages served to Foxglove or Lichtblick over WebSocket.

:class:`LiveServer` is a Foxglove WebSocket server (the ``foxglove-sdk`` package: a server in
its own native threads, subprotocol ``foxglove.sdk.v1``, which Foxglove and recent Lichtblick
releases speak) with one channel per recorded topic: the same topic, the same ``ros2msg``
schema and the same CDR bytes as the recording.  Logging a message never blocks the caller:
each client has a bounded queue (:data:`BACKLOG` messages) whose oldest message is dropped when
a viewer cannot keep up, so a slow viewer loses live messages and nothing else.

Addresses are ``[HOST:]PORT`` (:func:`parse_address`; the host defaults to 127.0.0.1, so
only this machine can connect unless another address is asked for).  :func:`check_free`
tells, before a run starts, whether the port can be listened on.
"""

import ipaddress
import socket
import threading
import time

__all__ = ['BACKLOG', 'CLOSE_TIMEOUT', 'DEFAULT_HOST', 'DEFAULT_PORT', 'check_free',
           'LiveError', 'LiveServer', 'MAX_WAIT', 'parse_address', 'servable']

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
#: messages queued per viewer before the oldest is dropped (about 2 s of a 1 kHz run's topics)
BACKLOG = 8192
#: the longest a run waits for a viewer before it starts (the nodes wait 60 s for each other)
MAX_WAIT = 30.0
#: seconds :meth:`LiveServer.close` waits for the viewers to take what is queued for them
CLOSE_TIMEOUT = 1.0


class LiveError(ValueError):
    """A live-view address that cannot be served (one line for the user)."""


def parse_address(text):
    """Return (host, port) of ``[HOST:]PORT``; :class:`LiveError` with one line otherwise."""
    raw = str(text).strip()
    host, sep, port = raw.rpartition(':')
    if not sep:
        host, port = DEFAULT_HOST, raw
    host = host.strip('[]') or DEFAULT_HOST
    try:
        p = int(port)
    except ValueError:
        raise LiveError(f'--live takes [HOST:]PORT, got {raw!r}') from None
    if not 1 <= p <= 65535:
        raise LiveError(f'--live port must be 1..65535, got {p}')
    if host != 'localhost':
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise LiveError(f'--live host must be an IP address or localhost, got '
                            f'{host!r}') from None
    return host, p


def check_free(host, port):
    """Raise :class:`LiveError` unless ``host:port`` can be listened on now."""
    family = socket.AF_INET6 if ':' in host else socket.AF_INET
    s = socket.socket(family, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((host, port))
    except OSError as e:
        why = 'in use' if e.errno == 98 else (e.strerror or str(e))
        raise LiveError(f'--live {host}:{port}: cannot listen there ({why})') from None
    finally:
        s.close()


def servable(text):
    """Return (host, port) of ``[HOST:]PORT`` once it is known free to listen on."""
    host, port = parse_address(text)
    check_free(host, port)
    return host, port


def _listener():
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        """Notes the first subscription of a viewer (a replay waits for it)."""

        def __init__(self):
            self.subscribed = threading.Event()

        def on_subscribe(self, client, channel):
            self.subscribed.set()

    return Listener()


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

    """

    def __init__(self, host, port, name='hybrid', wait=0.0):
        import foxglove
        self._fg = foxglove
        self.context = foxglove.Context()
        self.listener = _listener()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port,
                                                context=self.context,
                                                server_listener=self.listener,
                                                message_backlog_size=BACKLOG)
        except Exception as e:          # the SDK raises its own error kinds
            raise LiveError(f'--live {host}:{port}: cannot listen there ({e})') from None
        self.host = host
        self.channels = {}
        self.wait_until = time.monotonic() + float(wait)

    @property
    def port(self):
        """Return the port the server listens on."""
        return self.server.port

    def add_channel(self, topic, schema_name, schema_text):
        """Advertise ``topic`` with its ROS 2 message definition (CDR messages)."""
        if topic in self.channels:
            return
        data = schema_text if isinstance(schema_text, bytes) else str(schema_text).encode()
        schema = self._fg.Schema(name=schema_name, encoding='ros2msg', data=data)
        self.channels[topic] = self._fg.Channel(topic, message_encoding='cdr', schema=schema,
                                                context=self.context)

    def log(self, topic, data, log_time_ns):
        """Send one message's CDR bytes on ``topic`` to every viewer subscribed to it."""
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(bytes(data), log_time=int(log_time_ns))

    def viewer_or_timeout(self):
        """Tell whether a viewer has subscribed or the wait given at start is over."""
        return self.listener.subscribed.is_set() or time.monotonic() >= self.wait_until

    def wait_for_viewer(self, timeout):
        """Wait up to ``timeout`` s for a viewer to subscribe; True if one did."""
        return self.listener.subscribed.wait(timeout)

    def close(self, timeout=CLOSE_TIMEOUT):
        """
        Stop serving (viewers see the connection close), waiting at most ``timeout`` s.

        The SDK's ``stop`` waits for every viewer's queue to drain; a stuck viewer would hold
        it, and the process, forever.  It runs on a daemon thread that is left behind after
        ``timeout`` (the process still exits).
        """
        th = threading.Thread(target=self.server.stop, name='live-stop', daemon=True)
        th.start()
        th.join(timeout)
        return not th.is_alive()
