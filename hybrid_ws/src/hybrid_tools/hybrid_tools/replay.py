"""Republish a recording onto ROS so that live tools can watch a past run."""

import os
import time

from .errors import ToolError
from .recording import read_recording

__all__ = ['replay']


def replay(path, rate=1.0, domain=None, wait_subscribers=0.0):
    """Publish every recorded message, paced by the recorded receipt times / ``rate``.

    /clock is republished as recorded (lockstep runs) so that ``use_sim_time`` tools follow
    the problem time.  Returns the number of messages published.
    """
    read_recording(path)                      # validates the file (clear error if not ours)
    if domain is not None:
        os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message, Schema

    def get_message(name):
        pkg, kind, cls = name.split('/')
        import importlib
        return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     depth=5000, durability=DurabilityPolicy.VOLATILE)
    rclpy.init()
    node = rclpy.create_node('hybrid_replay')
    from rosgraph_msgs.msg import Clock
    from .recording import decode_joint_state
    pubs, schemas, channels = {}, {}, {}
    clock_pub, state_ch, has_clock = None, None, False
    n = 0
    try:
        with open(path, 'rb') as fh:
            t_first = None
            w_first = time.monotonic()
            for rec in StreamReader(fh, emit_chunks=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    typ = get_message(schemas[rec.schema_id].name)
                    pubs[rec.id] = node.create_publisher(typ, rec.topic, qos)
                    has_clock = has_clock or rec.topic == '/clock'
                    if rec.topic == '/plant/state':
                        state_ch = rec.id
                elif isinstance(rec, Message) and rec.channel_id in pubs:
                    if t_first is None and wait_subscribers:
                        # give live tools a moment to discover the replay's publishers
                        end = time.monotonic() + wait_subscribers
                        while (not any(p.get_subscription_count() for p in pubs.values())
                               and time.monotonic() < end):
                            time.sleep(0.01)
                        time.sleep(0.2)
                        w_first = time.monotonic()
                    if t_first is None:
                        t_first = rec.log_time
                    due = w_first + (rec.log_time - t_first) * 1e-9 / rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    pubs[rec.channel_id].publish(bytes(rec.data))
                    n += 1
                    if not has_clock and rec.channel_id == state_ch:
                        # a wall-clock recording has no /clock: derive it from problem time
                        if clock_pub is None:
                            clock_pub = node.create_publisher(Clock, '/clock', qos)
                        stamp, _, _ = decode_joint_state(rec.data)
                        c = Clock()
                        c.clock.sec = int(stamp)
                        c.clock.nanosec = int(round((stamp - int(stamp)) * 1e9)) % 1_000_000_000
                        clock_pub.publish(c)
    except Exception as e:  # noqa: BLE001
        if type(e).__name__ in ('McapError', 'EndOfFile', 'InvalidMagic', 'EOFError'):
            pass              # a truncated file: what was read has been replayed
        else:
            raise ToolError(f'replay failed: {e}') from None
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return n
