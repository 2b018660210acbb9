"""
What one turn of an rclpy executor costs a loop node (not a test).

A lockstep sample costs each process a few executor turns (the plant waits for its output, the
computer for the state, the recorder for every message), so the executor's own cost per turn is
part of every lockstep sample.  For rclpy's ``SingleThreadedExecutor`` (what the nodes use) and
the ``EventsExecutor`` of ``rclpy.experimental`` (where this rclpy has it), on one
:class:`hybrid_common.ros.LoopNode` with the entities of a run's node (six subscriptions, six
publishers, a timer), prints:

* an empty turn: ``spin_once(timeout_sec=0)`` with nothing to take, mean over the turns;
* a message: publish one small JointState to the node's own subscription and turn the executor
  until its callback ran, mean over the messages.

Each executor on a private ROS domain.  Options: ``--turns N`` (default 2000).
"""

import argparse
import time

from hybrid_common.ros import LOOP_QOS, LoopNode, pack
from hybrid_tools.processes import DomainLock
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState


def executors():
    """Return the (name, factory) of each executor this rclpy has."""
    out = [('SingleThreadedExecutor', lambda ctx: SingleThreadedExecutor(context=ctx))]
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return out
    return out + [('EventsExecutor', lambda ctx: EventsExecutor(context=ctx))]


def measure(make, turns):
    """Return (empty turn s, message s) of one executor."""
    lock = DomainLock()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lock.domain)
    try:
        node = LoopNode('bench_executor', context=ctx)
        got = [0]
        node.create_subscription(JointState, 'bench_executor', lambda m: got.__setitem__(
            0, got[0] + 1), LOOP_QOS)
        for k in range(5):
            node.create_subscription(JointState, f'bench_executor_in{k}', lambda m: None,
                                     LOOP_QOS)
            node.create_publisher(JointState, f'bench_executor_out{k}', LOOP_QOS)
        node.create_timer(0.5, lambda: None)
        pub = node.create_publisher(JointState, 'bench_executor', LOOP_QOS)
        ex = make(ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 5.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        t0 = time.perf_counter()
        for _ in range(turns):
            ex.spin_once(timeout_sec=0)
        empty = (time.perf_counter() - t0) / turns
        msg = pack(('a', 'b', 'c'), (1.0, 2.0, 3.0), 0.0)
        start = got[0]
        t0 = time.perf_counter()
        for i in range(turns):
            pub.publish(msg)
            while got[0] < start + i + 1:
                ex.spin_once(timeout_sec=0.05)
        message = (time.perf_counter() - t0) / turns
        ex.remove_node(node)
        node.destroy_node()
        return empty, message
    finally:
        rclpy.try_shutdown(context=ctx)
        lock.release()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--turns', type=int, default=2000, help='turns and messages (default 2000)')
    a = ap.parse_args()
    if not 10 <= a.turns <= 10 ** 6:
        ap.error(f'--turns must be 10..1000000, got {a.turns}')
    print(f'one loop node (6 subscriptions, 6 publishers, a timer), {a.turns} turns each')
    for name, make in executors():
        empty, message = measure(make, a.turns)
        print(f'{name:24s} empty turn {empty * 1e6:6.0f} us   message, publish to callback '
              f'{message * 1e6:6.0f} us')


if __name__ == '__main__':
    main()
