"""
Plain DDS ping-pong between two rclpy processes (the benchmark's baseline).

Usage: pingpong.py pong | ping SECONDS.  Same message type (JointState, 8 named values) and
QoS as the loop topics; ``ping`` prints one JSON line with round trips and messages per second.
"""

import json
import sys
import time

from hybrid_common.ros import LOOP_QOS, pack
from hybrid_common.topics import STATE_FIELDS
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState


def main():
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node(f'bench_{role}')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    if role == 'pong':
        pub = node.create_publisher(JointState, '/bench/pong', LOOP_QOS)
        node.create_subscription(JointState, '/bench/ping', lambda m: pub.publish(m), LOOP_QOS)
        try:
            ex.spin()
        except BaseException:  # noqa: BLE001
            pass
        return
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


if __name__ == '__main__':
    main()
