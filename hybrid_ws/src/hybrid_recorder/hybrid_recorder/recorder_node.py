"""MCAP recorder: every loop topic of a run, serialized messages written as received.

The file is a ROS 2 bag in MCAP form (profile ``ros2``, ``cdr`` messages, ``ros2msg``
schemas with their dependent definitions, ``offered_qos_profiles`` per channel) with a
``hybrid_run`` metadata record holding the whole run configuration.  Chunks are flushed
every ``flush_period`` seconds, so a SIGKILL loses at most that much; SIGINT/SIGTERM or the
end of the run give a complete, indexed file.
"""

import json
import os
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from mcap.writer import CompressionType, Writer
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String

from compensators import ConfigError
from hybrid_common import topics as tp
from hybrid_common.ros import (DIAG_QOS, LATCHED_QOS, LOOP_QOS, declare_run_config, init_or_report)

from .schema import full_definition, qos_yaml

_MSG = {'sensor_msgs/msg/JointState': JointState, 'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
        'rosgraph_msgs/msg/Clock': Clock, 'std_msgs/msg/String': String}
_QOS = {tp.STATE: LOOP_QOS, tp.APPLIED: LOOP_QOS, tp.OUTPUT: LOOP_QOS, tp.CLOCK: LOOP_QOS,
        tp.DIAGNOSTICS: DIAG_QOS, tp.STATUS: LATCHED_QOS}


class RecorderNode(Node):
    """Subscribes raw to every loop topic and appends the bytes to one MCAP file."""

    def __init__(self):
        super().__init__('hybrid_recorder')
        self.run, self.run_id = declare_run_config(self)
        self.path = self.declare_parameter(
            'output', '', ParameterDescriptor(description='MCAP file to write', read_only=True)).value
        self.flush_period = self.declare_parameter(
            'flush_period', 0.5, ParameterDescriptor(description='seconds between chunk flushes')).value
        if not self.path:
            raise ConfigError('parameter output (the MCAP file) must be given')
        d = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(d):
            raise ConfigError(f'parameter output: directory does not exist: {d}')
        self.fh = open(self.path, 'wb')
        self.writer = Writer(self.fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile='ros2', library='hybrid_recorder')
        self.writer.add_metadata('hybrid_run', {
            'config': json.dumps(self.run.to_dict(), sort_keys=True), 'run_id': self.run_id,
            'format': 'hybrid-loop/1', 'topics': json.dumps(tp.TYPES, sort_keys=True)})
        self.topics = [t for t in tp.TYPES if t != tp.CLOCK or self.run.clock == 'lockstep']
        self.channels, self.counts, self.subs = {}, {}, {}
        for topic in self.topics:
            typ = tp.TYPES[topic]
            sid = self.writer.register_schema(name=typ, encoding='ros2msg',
                                              data=full_definition(typ).encode())
            self.channels[topic] = self.writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=sid,
                metadata={'offered_qos_profiles': qos_yaml(_QOS[topic])})
            self.counts[topic] = 0
            self.subs[topic] = self.create_subscription(
                _MSG[typ], topic, self._make_cb(topic), _QOS[topic], raw=True)
        self.pub_ready = self.create_publisher(Bool, tp.READY, LATCHED_QOS)
        self.ready = False
        self.final = None
        self.final_at = None
        self.closed = False
        self.create_timer(0.02, self._check_ready)
        self.create_timer(self.flush_period, self._flush)
        self.create_timer(0.05, self._check_done)

    def _make_cb(self, topic):
        cid = self.channels[topic]

        def cb(data):
            if self.closed:
                return
            now = time.time_ns()
            self.writer.add_message(channel_id=cid, log_time=now, publish_time=now, data=data,
                                    sequence=self.counts[topic])
            self.counts[topic] += 1
            if topic == tp.STATUS:
                self._on_status(data)
        return cb

    def _on_status(self, data):
        # data is the CDR of std_msgs/String: 4-byte header, uint32 length, text
        try:
            n = int.from_bytes(data[4:8], 'little')
            st = json.loads(data[8:8 + n].rstrip(b'\0').decode())
        except (ValueError, UnicodeDecodeError):
            return
        if st.get('state') in ('done', 'overload'):
            self.final = st
            self.final_at = time.monotonic()

    def _check_ready(self):
        if self.ready:
            return
        need = {tp.STATE: 1, tp.APPLIED: 1, tp.OUTPUT: 1, tp.STATUS: 1, tp.DIAGNOSTICS: 2}
        if self.run.clock == 'lockstep':
            need[tp.CLOCK] = 1
        if all(self.subs[t].get_publisher_count() >= n for t, n in need.items()):
            self.ready = True
            self.pub_ready.publish(Bool(data=True))

    def _flush(self):
        if not self.closed:
            self.writer.flush()

    def _check_done(self):
        if self.final is None or self.closed:
            return
        have_all = (self.counts[tp.STATE] >= self.final.get('last_state_seq', -1) + 1
                    and self.counts[tp.APPLIED] >= self.final.get('last_applied_seq', -1) + 1
                    and self.counts[tp.OUTPUT] >= self.final.get('outputs_received', 0))
        waited = time.monotonic() - self.final_at
        if (have_all and waited > 0.3) or waited > 5.0:
            if not have_all:
                self.get_logger().warning('run ended but not every message arrived; closing anyway')
            raise SystemExit(0)

    def close(self):
        if self.closed:
            return
        self.closed = True
        self.writer.finish()
        self.fh.close()
        print(json.dumps({'output': self.path, 'messages': self.counts}), flush=True)


def main(args=None):
    if not init_or_report('recorder', args):
        return 2
    node = None
    code = 0
    try:
        node = RecorderNode()
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.spin()
    except ConfigError as e:
        print(f'recorder: error: {e}', file=sys.stderr)
        code = 2
    except SystemExit as e:
        code = int(e.code or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130          # stopped by a signal before the run ended (the file is complete)
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
