"""
MCAP recorder: every loop topic of a run, serialized messages written as received.

The file is a ROS 2 bag in MCAP form (profile ``ros2``, ``cdr`` messages, ``ros2msg``
schemas with their dependent definitions, ``offered_qos_profiles`` per channel, chunk and
data-section CRCs) with a ``hybrid_run`` metadata record holding the whole run configuration.
It is written to ``<output>.partial`` under an exclusive lock and put in place at the end
(``hybrid_common.files``); an existing output is never replaced unless ``force`` is set.
Chunks are flushed every ``flush_period`` seconds, so a SIGKILL loses at most that much;
SIGINT/SIGTERM or the end of the run give a complete, indexed file.

In lockstep the plant sends its states in blocks (``/plant/states``); each row of a block is
written as its own ``/plant/state`` message (the bytes a single state would have, see
:class:`hybrid_common.cdr.JointStateEncoder`), so the file is the same whichever way the states
travelled.  Messages a publisher sends again after a rematch (the loop topics are transient
local) are written once: each JointState topic by its ``seq`` counter, /clock by its time.
In lockstep the recorder is part of the barrier: it publishes how many messages it has taken on
``/recorder/ack`` and the plant never runs more than ``LOCKSTEP_WINDOW`` states ahead of it.
"""

import json
import os
import sys
import time

from compensators import ConfigError
from diagnostic_msgs.msg import DiagnosticArray
from hybrid_common import topics as tp
from hybrid_common.cdr import (CdrError, decode_clock, decode_joint_state, decode_string,
                               JointStateEncoder, PositionReader)
from hybrid_common.exits import EXIT_BAD_PARAM, EXIT_DONE, EXIT_FAILED
from hybrid_common.files import finalize, open_partial, OutputError, partial_path
from hybrid_common.live import LiveError, LiveServer, parse_address, WAITING
from hybrid_common.progress import ProgressReporter
from hybrid_common.ros import (CpuMeter, declare_node_parameters, declare_run_config,
                               LATCHED_QOS, LoopNode, pack, run_node, take_all, TOPIC_QOS)
from mcap.writer import CompressionType, Writer
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String

from .batch import BlockWriter
from .schema import full_definition, qos_yaml

_MSG = {'sensor_msgs/msg/JointState': JointState,
        'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
        'rosgraph_msgs/msg/Clock': Clock, 'std_msgs/msg/String': String}
#: acknowledge at least every this many state messages (and on a timer)
_ACK_EVERY = 200
#: seconds the recording stays open once it has every message the run's publishers say they
#: sent (then what the readers hold is taken and written, and the file is closed): a margin
#: for the messages not counted (the nodes' last diagnostics, written before their final
#: status), which arrive ahead of that status on this machine
_SETTLE = 0.02


class WriteFailed(RuntimeError):
    """
    The recording could not be written (disk full, I/O error); it ends the node.

    It carries no message of its own: the reason is in ``node.failed``, and :meth:`close`
    reports it once, with where what was written is.
    """


class HybridRecorderNode(LoopNode):
    """Subscribes raw to every loop topic and appends the bytes to one MCAP file."""

    def __init__(self):
        super().__init__(tp.RECORDER)
        self.watch_matches()
        self.run, self.run_id, progress = declare_run_config(self)
        self.exited_alone = False       # set when the recorder ends itself after the run
        layouts = tp.layouts(self.run.loop.model.states)
        self.seq_at = {topic: fields.index('seq') for topic, fields in layouts.items()}
        self.state_layout = layouts[tp.STATE]
        self.bad_blocks = 0
        (self.path, self.force, self.flush_period, live, live_wait,
         live_viewers) = declare_node_parameters(self, 'output', 'force', 'flush_period', 'live',
                                                 'live_wait', 'live_viewers')
        self.live = None
        if live:                # listening first: a port taken since the check is one line
            host, port = parse_address(live)
            # what it says of its viewers is escaped, bounded lines (hybrid_common.live)
            self.live = LiveServer(host, port, name=f'hybrid run {os.path.basename(self.path)}',
                                   wait=live_wait, max_viewers=live_viewers,
                                   note=lambda line: self.get_logger().warning(
                                       f'live view: {line}'))
        if not self.path:
            raise ConfigError('parameter output (the MCAP file) must be given')
        if not self.path.endswith('.mcap'):
            raise ConfigError(f'parameter output must name a .mcap file, got {self.path!r}')
        try:
            self.fh = open_partial(self.path, self.force)
        except OutputError as e:
            raise ConfigError(f'parameter output: {e}') from None
        self.closed = False
        self.failed = None
        self.writer = Writer(self.fh, chunk_size=1 << 20, compression=CompressionType.ZSTD,
                             enable_crcs=True, enable_data_crcs=True)
        self.writer.start(profile='ros2', library=tp.RECORDER)
        self.writer.add_metadata('hybrid_run', {
            'config': self.run.to_json(), 'run_id': self.run_id,
            'format': 'hybrid-loop/2', 'topics': json.dumps(tp.TYPES, sort_keys=True)})
        self.topics = list(tp.recorded_topics(self.run))
        self.channels, self.counts, self.subs = {}, {}, {}
        self.next_seq = dict.fromkeys(self.seq_at, 0)
        self.gaps = dict.fromkeys(self.seq_at, 0)
        self.duplicates = dict.fromkeys(self.topics, 0)
        self.last_clock = None
        self.status_seen = set()
        for topic in self.topics:
            typ = tp.TYPES[topic]
            definition = full_definition(typ)
            sid = self.writer.register_schema(name=typ, encoding='ros2msg',
                                              data=definition.encode())
            if self.live is not None:   # the same channels, schemas and bytes, to viewers
                self.live.add_channel(topic, typ, definition)
            self.channels[topic] = self.writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=sid,
                metadata={'offered_qos_profiles': qos_yaml(TOPIC_QOS[topic])})
            self.counts[topic] = 0
            if topic == tp.STATE:             # both clocks: the plant's blocks of states
                spec = (JointState, tp.STATE_BLOCK, self._block_cb(), TOPIC_QOS[topic])
            else:
                spec = (_MSG[typ], topic, self._make_cb(topic), TOPIC_QOS[topic])
            self.subs[topic] = self.create_subscription(*spec, raw=True)
        self.pub_ready = self.create_publisher(Bool, tp.READY, LATCHED_QOS)
        self.pub_ack = self.create_publisher(JointState, tp.ACK, LATCHED_QOS)
        self.acked = None
        self.ready = False
        self.cpu = CpuMeter()           # this process's CPU time from the run's start
        self.final = None
        self.final_digital = None
        self.final_guard = None
        self.final_at = None
        self.complete_at = None
        self.create_timer(0.02, self._check_ready)
        self.create_timer(0.02, self._ack)
        self.create_timer(self.flush_period, self._flush)
        self.create_timer(0.01, self._check_done)
        self.progress = ProgressReporter(progress, lambda: (
            sum(self.counts.values()),
            WAITING if self.live is not None and not self.live.viewer_or_timeout() else None))

    def _make_cb(self, topic):
        cid = self.channels[topic]
        seq_reader = PositionReader(self.seq_at[topic]) if topic in self.seq_at else None

        def cb(data):
            if self.closed or self.failed:
                return
            if not self._is_new(topic, seq_reader, data):
                self.duplicates[topic] += 1
                return
            self._write(topic, cid, time.time_ns(), data)
            if topic == tp.STATE and self.counts[topic] % _ACK_EVERY == 0:
                self._ack()
            elif topic == tp.STATUS:
                self._on_status(data)
        return cb

    def _block_cb(self):
        """
        Write each state of a block as its own ``/plant/state`` message (all in one step).

        Wall runs: each state's log time is the block's receipt less how much earlier, in wall
        time, the state was made than the block's last (a replay is paced as the states were).
        """
        topic, cid = tp.STATE, self.channels[tp.STATE]
        layout = self.state_layout
        wall = self.run.clock == 'wall'
        per_s = 1e9 / self.run.time_scale
        n, at = len(layout), self.seq_at[tp.STATE]
        block = BlockWriter(self.writer, cid, JointStateEncoder(layout, tp.FRAME_ID))

        def cb(data):
            if self.closed or self.failed:
                return
            try:
                _, names, pos = decode_joint_state(data)
            except CdrError:
                names, pos = (), ()
            if tuple(names) != layout or not pos or len(pos) % n:
                self.bad_blocks += 1
                if self.bad_blocks == 1:
                    self.get_logger().error(f'a message on {tp.STATE_BLOCK} is not a block of '
                                            'plant states; not recorded')
                return
            now = time.time_ns()
            before = self.counts[topic]
            rows = np.array(pos, dtype=float).reshape(-1, n)
            new = self._new_rows(topic, rows[:, at])
            if not new.all():
                self.duplicates[topic] += int(np.count_nonzero(~new))
                rows = rows[new]
            if not len(rows):
                return
            if wall:
                when = now - ((rows[-1, 0] - rows[:, 0]) * per_s).astype(np.int64)
            else:
                when = np.full(len(rows), now, dtype=np.int64)
            try:
                written = block.write(rows, when, self.counts[topic])
            except OSError as e:
                self._write_failed(e)
            self.counts[topic] += len(rows)
            if self.live is not None:               # never blocks: a slow viewer drops
                for i in range(len(rows)):
                    self.live.log(topic, written[i].tobytes(), int(when[i]))
            if self.counts[topic] // _ACK_EVERY != before // _ACK_EVERY:
                self._ack()
        return cb

    def _new_rows(self, topic, seqs):
        """Which of a block's sequence numbers are new (as :meth:`_new_seq` one by one)."""
        seqs = seqs.astype(np.int64)
        nxt = self.next_seq[topic]
        if len(seqs) > 1 and not np.all(np.diff(seqs) > 0):
            return np.array([self._new_seq(topic, int(q)) for q in seqs], dtype=bool)
        new = seqs >= nxt
        if new.any():
            k = int(np.count_nonzero(new))
            self.gaps[topic] += int(seqs[-1]) + 1 - nxt - k
            self.next_seq[topic] = int(seqs[-1]) + 1
        return new

    def _write(self, topic, cid, now, data):
        """Append one message to the file (a write error ends the recording: WriteFailed)."""
        try:
            self.writer.add_message(channel_id=cid, log_time=now, publish_time=now, data=data,
                                    sequence=self.counts[topic])
        except OSError as e:
            self._write_failed(e)
        self.counts[topic] += 1
        if self.live is not None:
            self.live.log(topic, data, now)         # never blocks: a slow viewer drops

    def _write_failed(self, e):
        """End the recording after the write error ``e`` (the reason kept in ``failed``)."""
        self.failed = f'cannot write {partial_path(self.path)}: {e.strerror or e}'
        raise WriteFailed() from None

    def _new_seq(self, topic, seq):
        """Tell whether ``seq`` is new on ``topic`` (counting a gap before it); else a repeat."""
        if seq < self.next_seq[topic]:
            return False
        self.gaps[topic] += seq - self.next_seq[topic]
        self.next_seq[topic] = seq + 1
        return True

    def _is_new(self, topic, seq_reader, data):
        """Tell whether a message is new (False: written already, sent again after a rematch)."""
        try:
            if seq_reader is not None:
                return self._new_seq(topic, int(seq_reader.read(data)))
            elif topic == tp.CLOCK:
                t = decode_clock(data)
                if self.last_clock is not None and t <= self.last_clock:
                    return False
                self.last_clock = t
            elif topic == tp.STATUS:
                if data in self.status_seen:
                    return False
                self.status_seen.add(bytes(data))
        except (CdrError, IndexError, ValueError, OverflowError):
            return True            # not ours to judge: record it, the analysis will say
        return True

    def _ack(self):
        counts = tuple(self.counts.get(k, 0) for k in (tp.STATE, tp.CLOCK, tp.OUTPUT, tp.APPLIED))
        if counts != self.acked and not self.closed:
            self.acked = counts
            self.pub_ack.publish(pack(tp.ACK_FIELDS, counts, 0.0))

    def _on_status(self, data):
        try:
            st = json.loads(decode_string(data))
        except (CdrError, ValueError):
            return
        if tp.is_plant_final(st):
            self.final = st
            self.final_at = time.monotonic()
        elif tp.is_computer_final(st):
            self.final_digital = st
        elif tp.is_guard_final(st):
            self.final_guard = st

    def _check_ready(self):
        if self.ready:
            return
        need = {tp.STATE: 1, tp.APPLIED: 1, tp.OUTPUT: 1, tp.STATUS: 2, tp.DIAGNOSTICS: 2}
        if self.run.clock == 'lockstep':
            need[tp.CLOCK] = 1
        if self.run.guard:
            need.update({tp.GUARD_STATUS: 1, tp.STATUS: 3, tp.DIAGNOSTICS: 3})
        if self.run.loop.excited:
            need[tp.EXCITATION] = 1
        if self.live is not None and not self.live.viewer_or_timeout():
            return                  # the run starts once a viewer watches (or live_wait passed)
        if all(self.subs[t].get_publisher_count() >= n for t, n in need.items()):
            self.ready = True
            self.cpu.start()
            self.pub_ready.publish(Bool(data=True))

    def _flush(self):
        if not self.closed and not self.failed:
            try:
                self.writer.flush()
            except OSError as e:
                self.failed = f'cannot write {partial_path(self.path)}: {e.strerror or e}'
                raise WriteFailed() from None

    def missing(self):
        """Return what the recording still lacks of what the publishers said they sent (dict)."""
        want = tp.sent_counts(self.final or {}, self.final_digital, self.run.clock,
                              self.final_guard)
        return {topic: n - self.counts.get(topic, 0) for topic, n in want.items()
                if self.counts.get(topic, 0) < n}

    def renew_subscriptions(self, gap):
        """
        Renew every subscription and the acknowledgement writer after this process was stopped.

        As every node does (:meth:`hybrid_common.ros.LoopNode.renew_subscriptions`); the
        acknowledgement writer too, so that the plant matches it anew and takes its latest
        count (its history), and what was already written is dropped by sequence number.
        """
        if self.closed:
            return {}
        new = super().renew_subscriptions(gap)
        for topic, sub in self.subs.items():
            self.subs[topic] = new.get(id(sub), sub)
        self.destroy_publisher(self.pub_ack)
        self.pub_ack = self.create_publisher(JointState, tp.ACK, LATCHED_QOS)
        self.acked = None
        return new

    def _check_done(self):
        if self.final is None or self.closed:
            return
        now = time.monotonic()
        waited = now - self.final_at
        complete = not self.missing() and self.final_digital is not None and (
            self.final_guard is not None or not self.run.guard)
        if complete and self.complete_at is None:
            self.complete_at = now
        if (complete and now - self.complete_at >= _SETTLE) or waited > 10.0:
            if not complete:
                self.get_logger().warning(f'run ended but the recording lacks {self.missing()} '
                                          '(digital final report '
                                          f'{"received" if self.final_digital else "missing"}); '
                                          'closing anyway')
            self.drain()
            self.exited_alone = True
            self.context.try_shutdown()

    def drain(self):
        """Write every message the readers hold (the run's last, not yet taken)."""
        for sub in self.subs.values():
            for data, _ in take_all(sub):
                if self.closed or self.failed:
                    return
                sub.callback(data)

    def close(self):
        """Finish the file and put it in place; returns an exit status."""
        if self.closed:
            return EXIT_DONE
        self.closed = True
        code = EXIT_DONE
        try:
            self.writer.finish()
            self.fh.flush()
            os.fsync(self.fh.fileno())
        except OSError as e:
            why = f'cannot write {partial_path(self.path)}: {e.strerror or e}'
            self.failed = self.failed or why
        finally:
            try:
                self.fh.close()
            except OSError as e:
                why = f'cannot write {partial_path(self.path)}: {e.strerror}'
                self.failed = self.failed or why
        where = self.path
        try:
            where = finalize(self.path, self.force)
        except (OutputError, OSError) as e:
            print(f'{tp.RECORDER}: error: {e}', file=sys.stderr)
            where = partial_path(self.path)
            code = EXIT_FAILED
        if self.failed:
            print(f'{tp.RECORDER}: error: {self.failed} (what was written is in {where})',
                  file=sys.stderr)
            code = EXIT_FAILED
        report = {'output': where, 'messages': self.counts, 'duplicates': self.duplicates,
                  'gaps': self.gaps, **self.cpu.report()}
        if self.live is not None:
            self.live.close()
            report['live'] = dict(self.live.report(), line=self.live.summary_line())
        if self.bad_blocks:
            report['bad_blocks'] = self.bad_blocks
        print(json.dumps(report), flush=True)
        return code


def _finish(node, code):
    closed = node.close()
    return code if closed == EXIT_DONE else closed


def main(args=None):
    # the recorder ends itself once the run's final reports are in (exited_alone: status 0);
    # a return of spin() before that is a signal, and the file is complete either way
    return run_node(tp.RECORDER, HybridRecorderNode, args, finish=_finish,
                    errors={WriteFailed: EXIT_FAILED, LiveError: EXIT_BAD_PARAM})


if __name__ == '__main__':
    sys.exit(main())
