"""
Republish a recording onto ROS, or serve it to Foxglove, so that live tools can watch a past run.

Only messages whose chunk passed its CRC are published (the same reading as ``analyze``);
every publisher waits until each matched subscriber has acknowledged everything before the
node is destroyed, so the end of a file is never dropped.  A damaged or cut file is replayed
as far as it is sound and then reported (exit status 1).
"""

import time

from hybrid_common import topics as tp
from hybrid_common.cdr import CdrError, decode_joint_state

from .errors import ToolError
from .recording import read_recording, scan_messages

__all__ = ['RATE_RANGE', 'replay', 'ReplayIncomplete', 'serve_recording', 'STUCK']

#: the speed factors a replay takes (``--rate``): a thousandth to a million times the recording
RATE_RANGE = (1e-3, 1e6)


class ReplayIncomplete(ToolError):
    """The file was replayed only as far as it is sound."""


def _message_class(name):
    import importlib
    pkg, kind, cls = name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)


def replay(path, rate=1.0, domain=None, wait_subscribers=0.0, ack_timeout=30.0):
    """
    Publish every sound recorded message, paced by the receipt times / ``rate``.

    /clock is republished as recorded (lockstep runs: one tick per sample instant) or derived
    from the problem time of the plant states (wall runs: one per state) so that
    ``use_sim_time`` tools follow the problem time.

    Returns the number of messages published.

    Raises
    ------
    RecordingError
        The file is not a recording of this project.
    ReplayIncomplete
        The file is damaged or cut: what was sound has been replayed.
    ToolError
        The subscribers did not acknowledge every message within ``ack_timeout`` s.

    """
    scan = scan_messages(path)
    rec = read_recording(path, scan=scan)     # validates the file (clear error if not ours)
    import rclpy
    from rclpy.duration import Duration
    from rosgraph_msgs.msg import Clock
    from hybrid_common.ros import LOOP_QOS, TOPIC_QOS
    msgs = sorted(scan.messages, key=lambda m: m.log_time)
    ctx = rclpy.Context()
    ctx.init(domain_id=domain) if domain is not None else ctx.init()
    node = rclpy.create_node('hybrid_replay', context=ctx)
    pubs = {}
    for m in msgs:
        if m.topic not in pubs and m.schema is not None:
            pubs[m.topic] = node.create_publisher(_message_class(m.schema.name), m.topic,
                                                  TOPIC_QOS.get(m.topic, LOOP_QOS))
    clock_pub = None
    if tp.CLOCK not in pubs and tp.STATE in pubs:
        # a wall-clock recording has no /clock: derive it from problem time
        clock_pub = node.create_publisher(Clock, tp.CLOCK, LOOP_QOS)
    n = 0
    try:
        if wait_subscribers and pubs:
            end = time.monotonic() + wait_subscribers
            while (not any(p.get_subscription_count() for p in pubs.values())
                   and time.monotonic() < end):
                time.sleep(0.01)
            time.sleep(0.2)
        w_first = time.monotonic()
        t_first = msgs[0].log_time if msgs else 0
        for m in msgs:
            pub = pubs.get(m.topic)
            if pub is None:
                continue
            due = w_first + (m.log_time - t_first) * 1e-9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pub.publish(bytes(m.data))
            n += 1
            if clock_pub is not None and m.topic == tp.STATE:
                try:
                    stamp, _, _ = decode_joint_state(m.data)
                except CdrError:
                    continue
                c = Clock()
                c.clock.sec, c.clock.nanosec = tp.to_stamp(stamp)
                clock_pub.publish(c)
        unacked = [t for t, p in list(pubs.items()) + [(tp.CLOCK, clock_pub)]
                   if p is not None and not p.wait_for_all_acked(Duration(seconds=ack_timeout))]
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    if unacked:
        raise ToolError(f'replayed {n} messages, but the subscribers of {", ".join(unacked)} did '
                        f'not acknowledge them all within {ack_timeout:g} s')
    if rec.truncated or rec.damage or rec.index_damaged:
        # a file cut inside its summary has every message, but it is a cut file all the same
        raise ReplayIncomplete(f'replayed the {n} sound messages of {path}; the file is damaged: '
                               + '; '.join(rec.damage or rec.problems))
    return n


def serve_recording(path, host, port, rate=1.0, wait_viewer=0.0, linger=1.0, on_ready=None,
                    max_viewers=None, note=None):
    """
    Serve every sound recorded message to Foxglove viewers, paced by receipt times / ``rate``.

    No ROS is involved: the channels are the recording's (topic, ``ros2msg`` schema, CDR
    bytes, each message's log time).  The first message waits up to ``wait_viewer`` s for a
    viewer to subscribe; after the last the server stays up ``linger`` s.  ``on_ready(port)``
    is called once the server listens.  Nothing runs against the clock here, so a viewer
    that falls behind is waited for (:data:`STUCK` s at most, then not again until it has
    caught up; the pacing resumes where it was) before its backlog would drop a message; what
    is dropped all the same is counted.  Returns the server's
    :meth:`~hybrid_common.live.LiveServer.report` with ``served``, the number of messages
    served, and ``line``, its one-line summary.

    Raises
    ------
    RecordingError
        The file is not a recording of this project.
    hybrid_common.live.LiveError
        The address cannot be listened on.
    ReplayIncomplete
        The file is damaged or cut: what was sound has been served.

    """
    from hybrid_common.live import BACKLOG, LiveServer, MAX_VIEWERS
    scan = scan_messages(path)
    rec = read_recording(path, scan=scan)
    msgs = sorted((m for m in scan.messages if m.schema is not None), key=lambda m: m.log_time)
    server = LiveServer(host, port, name=f'hybrid replay {path}', note=note,
                        max_viewers=MAX_VIEWERS if max_viewers is None else max_viewers)
    n = 0
    high = BACKLOG // 2
    try:
        for m in msgs:
            server.add_channel(m.topic, m.schema.name, m.schema.data)
        if on_ready is not None:
            on_ready(server.port)
        if wait_viewer:
            server.wait_for_viewer(wait_viewer)
            time.sleep(0.2)                  # its other subscriptions follow the first
        w_first = time.monotonic()
        t_first = msgs[0].log_time if msgs else 0
        stuck = False                        # a viewer did not catch up: it drops instead
        for m in msgs:
            backlog = server.backlog()
            if backlog > high and not stuck:  # a viewer behind: give it time to catch up
                waited = _catch_up(server, high // 2)
                w_first += waited
                stuck = waited >= STUCK
            elif backlog <= high // 2:
                stuck = False
            delay = w_first + (m.log_time - t_first) * 1e-9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            server.log(m.topic, m.data, m.log_time)
            n += 1
        time.sleep(linger)
    finally:
        server.close()
    report = dict(server.report(), served=n, line=server.summary_line())
    if rec.truncated or rec.damage or rec.index_damaged:
        raise ReplayIncomplete(f'served the {n} sound messages of {path} ({report["line"]}); '
                               'the file is damaged: ' + '; '.join(rec.damage or rec.problems))
    return report


#: seconds a replay waits, each time, for a viewer that falls behind to catch up
STUCK = 2.0


def _catch_up(server, low):
    """Wait until no viewer has more than ``low`` messages queued, or :data:`STUCK` s."""
    start = time.monotonic()
    while server.backlog() > low and time.monotonic() - start < STUCK:
        time.sleep(0.005)
    return time.monotonic() - start
