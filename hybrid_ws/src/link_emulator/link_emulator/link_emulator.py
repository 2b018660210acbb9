"""
Link-emulator node: the computer-plant link's added delay and jitter, in order.

This kernel has no ``netem``, so a run across hosts with ``--link delay=D[,jitter=J]`` gets
this node on a host of its own: it takes ``/computer/output`` (direction ``to_plant``) and
``/plant/state`` or, in lockstep, the state blocks ``/plant/states`` (``to_computer``), holds
each message D wall seconds plus a jitter drawn from a generator seeded by the run's link
settings, and republishes it on the delayed topic (``hybrid_common.topics.LINKED``) the
receiving node is remapped to.  A drifting delay (``delay=T:D/T:D/...``) is taken at the
wall time since the first message the link carried.  A message is never sent
before the one received ahead of it (a FIFO link: the jitter delays, it does not reorder).
The recorder keeps the originals; what the link did shows in the plant's applied instants.
"""

import heapq
import sys
import threading
import time

from compensators import ConfigError
from hybrid_common import topics as tp
from hybrid_common.progress import ProgressReporter
from hybrid_common.ros import declare_run_config, LOOP_QOS, LoopNode, run_node
import numpy as np
from sensor_msgs.msg import JointState


class LinkEmulatorNode(LoopNode):
    """Relay the delayed directions of the link, each through a FIFO with a seeded jitter."""

    def __init__(self):
        super().__init__(tp.LINK)
        self.run, self.run_id, progress = declare_run_config(self)
        f = self.run.link_faults
        if f is None or not f.emulated:
            raise ConfigError('the link emulator needs link faults with a delay or jitter')
        self.faults = f
        self.rng = np.random.default_rng(f.seed)
        self.lock = threading.Lock()
        self.wake = threading.Condition(self.lock)
        self.queue = []           # (due monotonic time, order, publisher, message)
        self.order = 0
        self.last_due = {}
        self.relayed = 0
        self.t0 = None            # the first message's arrival: a drifting delay's origin
        self.stopped = False
        self.pubs = {}
        # the computer reads the state blocks in lockstep, the single states in wall runs
        skip = tp.STATE if self.run.clock == 'lockstep' else tp.STATE_BLOCK
        for topic, direction in tp.LINK_DIRECTION.items():
            if topic != skip and f.direction in ('both', direction):
                pub = self.create_publisher(JointState, tp.LINKED[topic], LOOP_QOS)
                self.pubs[topic] = pub
                self.create_subscription(JointState, topic,
                                         lambda m, t=topic: self.on_message(t, m), LOOP_QOS)
        self.thread = threading.Thread(target=self._sender, name='link', daemon=True)
        self.thread.start()
        self.progress = ProgressReporter(progress, lambda: (self.relayed, None))

    def _delay(self, now):
        f = self.faults
        base = f.delay_at(now - self.t0)
        if f.jitter <= 0:
            return base
        if f.distribution == 'uniform':
            d = base + self.rng.uniform(-f.jitter, f.jitter)
        else:
            d = base + self.rng.normal(0.0, f.jitter)
        return max(d, 0.0)

    def on_message(self, topic, msg):
        now = time.monotonic()
        with self.wake:
            if self.t0 is None:
                self.t0 = now
            due = max(now + self._delay(now), self.last_due.get(topic, 0.0))
            self.last_due[topic] = due
            heapq.heappush(self.queue, (due, self.order, topic, msg))
            self.order += 1
            self.wake.notify()

    def _sender(self):
        while True:
            with self.wake:
                while not self.stopped and (not self.queue or
                                            self.queue[0][0] > time.monotonic()):
                    timeout = (self.queue[0][0] - time.monotonic()) if self.queue else None
                    self.wake.wait(timeout if timeout is None else max(timeout, 0.0))
                if self.stopped:
                    return
                _, _, topic, msg = heapq.heappop(self.queue)
            try:
                self.pubs[topic].publish(msg)
            except RuntimeError:          # the context is shutting down
                return
            self.relayed += 1

    def stop(self):
        """Stop the sender thread (messages still held are dropped with the link)."""
        with self.wake:
            self.stopped = True
            self.wake.notify()
        self.thread.join(timeout=5.0)


def _finish(node, code):
    node.stop()
    return code


def main(args=None):
    return run_node(tp.LINK, LinkEmulatorNode, args, finish=_finish)


if __name__ == '__main__':
    sys.exit(main())
