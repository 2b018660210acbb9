"""
Plain DDS ping-pong between two rclpy processes (the benchmark's baseline).

Usage: pingpong.py pong [rt] | ping SECONDS | paced PERIOD SECONDS.  Same message type
(JointState, 8 named values) and QoS as the loop topics; ``ping`` prints one JSON line with
round trips and messages per second (back to back); ``paced`` sends one message every PERIOD
seconds from a SCHED_FIFO thread, as the loop's frame threads do, and prints the round-trip
times' p50, p99 and max (seconds) and how many pongs never came back; ``rt``: the pong's
threads SCHED_FIFO too (the paced ping's always are).
"""

import json
import sys
import time

from hybrid_common.ros import LOOP_QOS, make_process_realtime, pack
from hybrid_common.topics import STATE_FIELDS
from hybrid_tools.capacity import send_paced
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState


def main():
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node(f'bench_{role}')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    if 'rt' in sys.argv[2:] or role == 'paced':
        make_process_realtime()       # as the loop's processes are (every thread SCHED_FIFO)
    if role == 'pong':
        pub = node.create_publisher(JointState, '/bench/pong', LOOP_QOS)
        node.create_subscription(JointState, '/bench/ping', lambda m: pub.publish(m), LOOP_QOS)
        try:
            ex.spin()
        except BaseException:  # noqa: BLE001
            pass
        node.destroy_node()
        rclpy.try_shutdown()
        return
    if role == 'paced':
        return paced(node, ex, float(sys.argv[2]), float(sys.argv[3]))
    seconds = float(sys.argv[2])
    pub = node.create_publisher(JointState, '/bench/ping', LOOP_QOS)
    got = [0]
    node.create_subscription(JointState, '/bench/pong',
                             lambda m: got.__setitem__(0, got[0] + 1), LOOP_QOS)
    deadline = time.monotonic() + 30
    while (pub.get_subscription_count() < 1) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(1.0)
    msg = pack(STATE_FIELDS, [0.0] * len(STATE_FIELDS), 0.0)
    # warm up
    for _ in range(50):
        want = got[0] + 1
        pub.publish(msg)
        while got[0] < want:
            ex.spin_once(timeout_sec=1.0)
    n = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        want = got[0] + 1
        pub.publish(msg)
        while got[0] < want:
            ex.spin_once(timeout_sec=1.0)
        n += 1
    el = time.monotonic() - t0
    print(json.dumps({'round_trips': n, 'seconds': el, 'round_trips_per_s': n / el,
                      'messages_per_s': 2 * n / el}))
    node.destroy_node()
    rclpy.try_shutdown()


def paced(node, ex, period, seconds):
    """Round-trip times of one message per ``period`` (the pong's executor answers each)."""
    import threading
    import numpy as np
    pub = node.create_publisher(JointState, '/bench/ping', LOOP_QOS)
    back = {}
    node.create_subscription(JointState, '/bench/pong',
                             lambda m: back.setdefault(int(m.position[0]), time.monotonic()),
                             LOOP_QOS)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(1.0)
    n = int(seconds / period)
    sent = [0.0] * n
    rows = [[0.0] * len(STATE_FIELDS) for _ in range(n)]
    msgs = [pack(STATE_FIELDS, [float(k)] + rows[k][1:], 0.0) for k in range(n)]

    th = threading.Thread(target=send_paced, args=(pub.publish, msgs, period, sent, 0.2),
                          daemon=True)
    th.start()
    end = time.monotonic() + seconds + 2.0
    while (th.is_alive() or len(back) < n) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    rtt = np.array([back[k] - sent[k] for k in range(n) if k in back])
    print(json.dumps({'period': period, 'sent': n, 'lost': n - rtt.size,
                      'p50': float(np.percentile(rtt, 50)), 'p99': float(np.percentile(rtt, 99)),
                      'max': float(rtt.max())}))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
