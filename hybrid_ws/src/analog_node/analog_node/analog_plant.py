"""
Analog-plant node: exact integration for the held input, fine-step state publication.

In a wall run every fine-step state is its own ``/plant/state`` message for the computer, and
the recorder takes them in blocks (``/plant/states``, one per ``WALL_BLOCK_SECONDS`` of wall
time or ``BLOCK_ROWS`` states), so that it keeps up at real-time hybrid simulation rates with
one message where there were ten or more.  In lockstep the
states travel in blocks on ``/plant/states`` (``hybrid_common.topics.STATE_BLOCK``): a block
ends with each sample state and before the plant waits for a peer, so the computer gets each
sample state at once and the recorder every state, at one message per sample interval instead
of one per fine step; ``/clock`` is published at each sample instant.

Exit status (``hybrid_common.topics``): 0 run complete, 3 overload, 2 bad parameter,
4 peer not found at start, 130 stopped by a signal, 1 other.
"""

import json
import math
import sys
import threading
import time

from compensators.sim import AnalogPlant, outputs_of
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.exits import EXIT_DONE, EXIT_OVERLOAD, EXIT_PEER
from hybrid_common.progress import ProgressReporter
from hybrid_common.ros import (CpuMeter, declare_node_parameters, declare_run_config, DIAG_QOS,
                               diag_timer, LATCHED_QOS, LOOP_QOS, loop_reader_qos, LoopNode,
                               make_process_realtime, make_thread_realtime, pack, quiet_memory,
                               RawPacker, run_node, status_json, take_all, unpack, unpack_raw)
import rclpy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String

_ACK_STATE = tp.ACK_FIELDS.index('state')
_ACK_CLOCK = tp.ACK_FIELDS.index('clock')
_ACK_OUTPUT = tp.ACK_FIELDS.index('output')
_ACK_APPLIED = tp.ACK_FIELDS.index('applied')
_GUARD_J = tp.GUARD_FIELDS.index('j')
_GUARD_T = tp.GUARD_FIELDS.index('t')
_GUARD_LEVEL = tp.GUARD_FIELDS.index('level')


class PeerTimeout(RuntimeError):
    pass


#: wall seconds: a latched plant whose fine step is shorter takes its outputs in the ticker
#: (T = 1 ms, steps of 0.5 ms: the run completes, 55 % on time, instead of overloading in
#: 40 ms); with longer steps the executor applies them on arrival (T = 2 ms, steps of 1 ms:
#: 99-100 % on time against 96 % when polled at the steps)
POLL_BELOW = 0.75e-3


class AnalogPlantNode(LoopNode):
    """The plant: holds the last output, integrates exactly, publishes its state."""

    def __init__(self):
        super().__init__(tp.PLANT)
        self.watch_matches()
        self.run, self.run_id, progress = declare_run_config(self)
        (self.wait_for_recorder, self.startup_timeout,
         self.max_state_rate) = declare_node_parameters(
            self, 'wait_for_recorder', 'startup_timeout', 'max_state_rate')
        cfg = self.run.loop
        self.cfg = cfg
        self.plant = AnalogPlant(cfg)
        self.state_names = cfg.model.states
        self.state_layout = tp.state_fields(self.state_names)
        self.lockstep = self.run.clock == 'lockstep'
        self.pub_state = self.create_publisher(
            JointState, tp.STATE_BLOCK if self.lockstep else tp.STATE, LOOP_QOS)
        # wall: the recorder's blocks of states (lockstep: pub_state carries the blocks)
        self.pub_block = (self.pub_state if self.lockstep else
                          self.create_publisher(JointState, tp.STATE_BLOCK, LOOP_QOS))
        self.block_rows = tp.BLOCK_ROWS
        # a wall run's per-step messages, serialized once per step without a message object
        self.raw_state = RawPacker(self.state_layout)
        self.raw_applied = RawPacker(tp.APPLIED_FIELDS)
        self.block = []                 # the states not yet sent in a block (rows, flattened)
        self.block_t = 0.0
        self.clocks = 0
        self.clock_taken = 0
        self.pub_applied = self.create_publisher(JointState, tp.APPLIED, LOOP_QOS)
        self.pub_status = self.create_publisher(String, tp.STATUS, LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS, DIAG_QOS)
        self.pub_clock = (self.create_publisher(Clock, tp.CLOCK, LOOP_QOS)
                          if self.lockstep else None)
        self.io_node = None
        h_wall = cfg.period / self.run.fine_steps / self.run.time_scale
        if (self.run.clock == 'wall' and self.run.release == 'latched'
                and max(h_wall, 1.0 / self.max_state_rate) < POLL_BELOW):
            # latched, fine steps under POLL_BELOW: the ticker takes the outputs itself at
            # each step, from a reader on a node no executor spins (at 2 kHz the executor's
            # thread waits for the interpreter behind the ticker and holds the outputs late)
            self.io_node = rclpy.create_node(tp.PLANT + '_io', context=self.context)
            self.sub_out = self.io_node.create_subscription(
                JointState, tp.OUTPUT, lambda m: None, loop_reader_qos(self.run), raw=True)
        else:
            self.sub_out = self.create_subscription(JointState, tp.OUTPUT, self.on_output,
                                                    loop_reader_qos(self.run))
        self.recorder_ready = not self.wait_for_recorder
        self.sub_ready = self.create_subscription(Bool, tp.READY, self.on_ready, LATCHED_QOS)
        # wall clock: the computer says when its reader has the states (its 'ready' status)
        self.computer_ready = self.lockstep
        self.sub_status = (None if self.lockstep else self.create_subscription(
            String, tp.STATUS, self.on_status, LATCHED_QOS))
        self.sub_ack = self.create_subscription(JointState, tp.ACK, self.on_ack, LATCHED_QOS)
        # lockstep with a guard: its verdict on sample j is in before sample j + 1 is published;
        # with the stop policy, the first ALARM ends the run at the next sample instant
        self.guarded = bool(self.run.guard) and self.run.clock == 'lockstep'
        self.stop_on_alarm = self.run.guard == 'stop'
        self.guard_done = -1
        self.guard_stop = None          # (sample j, problem time) of the first ALARM
        self.sub_guard = (self.create_subscription(JointState, tp.GUARD_STATUS, self.on_guard,
                                                   LOOP_QOS)
                          if self.guarded or self.stop_on_alarm else None)
        # lockstep window: states the recorder has taken, last sample state the computer answered
        self.recorder_taken = -1
        self.outputs_taken = 0          # outputs and applied inputs the recorder has taken
        self.applied_taken = 0
        self.answered_seq = -1
        self.waiting = None
        self.received = {}
        self.next_release = 0           # lockstep: the next output to apply
        self._last_finite = tuple(float(v) for v in cfg.x0)
        self.seq = 0
        self.applied_seq = 0
        self.outputs_received = 0
        self.held_j = -1
        self.overloaded = False
        # each state's overload limit: the plant document's, capped by the run's
        self.limits = cfg.model.state_limits(self.run.overload)
        self.rig = self.cfg.rig
        self.interlock = None             # the measured force that tripped the rig's limit
        self.finished = False
        self.state_rate_cap = None
        self.lock = threading.Lock()
        self.latched = self.run.release == 'latched'
        self.newest_only = self.run.late_output == 'newest'
        self.due = []                   # latched release: (due instant, j, y) not yet applied
        self.late_outputs = 0           # took effect over half a period after their instant
        self.arrived_late = 0           # latched: arrived once the plant had passed their instant
        self.skipped_stale = 0          # ... and skipped: their successor was due (newest)
        self.t0_wall = None
        self.late_ticks = 0
        self.samples_flagged = 0
        self.duplicates = 0
        self.nonfinite = False
        self.progress = ProgressReporter(progress, lambda: (self.seq, self.waiting))
        self.cpu = CpuMeter()           # this process's CPU time in the run (final status)

    # ---- messages ----------------------------------------------------------------------
    def on_ready(self, msg):
        self.recorder_ready = self.recorder_ready or bool(msg.data)

    def on_status(self, msg):
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        if tp.is_computer_ready(st) and st.get('run_id') == self.run_id:
            self.computer_ready = True

    def on_ack(self, msg):
        if len(msg.position) == len(tp.ACK_FIELDS):
            self.recorder_taken = max(self.recorder_taken, int(msg.position[_ACK_STATE]) - 1)
            self.clock_taken = max(self.clock_taken, int(msg.position[_ACK_CLOCK]))
            self.outputs_taken = max(self.outputs_taken, int(msg.position[_ACK_OUTPUT]))
            self.applied_taken = max(self.applied_taken, int(msg.position[_ACK_APPLIED]))

    def on_guard(self, msg):
        j = int(msg.position[_GUARD_J])
        self.guard_done = max(self.guard_done, j)
        if self.stop_on_alarm and msg.position[_GUARD_LEVEL] >= 2 and (
                self.guard_stop is None or j < self.guard_stop[0]):
            self.guard_stop = (j, float(msg.position[_GUARD_T]))

    def wait_guard(self, ex, j):
        """Lockstep with a guard: its verdict on sample ``j`` (waits as long as it takes)."""
        if self.guarded and self.guard_done < j:
            self.flush_block()
            self.waiting = f'{tp.GUARD} (verdict on sample {j})'
            while self.guard_done < j:
                ex.spin_once(timeout_sec=0.05)
            self.waiting = None

    def on_output(self, msg):
        d = unpack(msg)
        j = int(d['j'])
        if self.run.clock == 'lockstep':
            # a peer that rematched gets the history again: keep each output once
            if j in self.received or j < self.next_release:
                self.duplicates += 1
                return
            self.outputs_received += 1
            self.received[j] = d['y']
            self.answered_seq = max(self.answered_seq, int(d.get('state_seq', -1)))
        else:
            with self.lock:
                if self.finished:
                    return
                if j <= self.held_j:
                    self.duplicates += 1
                    return
                self.outputs_received += 1
                self._take_wall(j, d)

    def publish_state(self, sample_j):
        x = self.plant.measured()
        u, mom = self.plant.input_at(), self.plant.applied_moment()
        if all(map(math.isfinite, x + (u, mom))):
            self._last_finite = x
            over = self.cfg.model.beyond(x, self.limits) is not None
            if self.rig is not None and not over:
                force = self.rig.force_exceeded(outputs_of(self.cfg.model, x))
                if force is not None:          # the rig's interlock
                    over, self.interlock = True, force
        else:
            # never publish a non-finite value: it is an overload at the last finite state
            self.nonfinite, over = True, True
            x, u, mom = self._last_finite, 0.0, 0.0
        t = self.plant.t
        row = (t,) + x + (u, mom, self.seq, sample_j, 1.0 if over else 0.0, self.held_j)
        self.seq += 1
        if not self.lockstep:
            self.pub_state.publish(self.raw_state.pack(row, t))
            if not self.block:
                self.block_t = t
            self.block.extend(row)
            if len(self.block) >= self.block_rows * len(row):
                self.flush_block()
        else:
            if not self.block:
                self.block_t = t
            self.block.extend(row)
            if sample_j >= 0 or len(self.block) >= tp.BLOCK_ROWS * len(row):
                self.flush_block()
            if sample_j >= 0:
                c = Clock()
                c.clock.sec, c.clock.nanosec = tp.to_stamp(t)
                self.pub_clock.publish(c)
                self.clocks += 1
        if sample_j >= 0:
            self.samples_flagged += 1
        if over:
            self.overloaded = True
        return over

    def flush_block(self):
        """Send the states not yet sent in a block as one (nothing if there are none)."""
        if self.block:
            self.pub_block.publish(pack(self.state_layout, self.block, self.block_t))
            self.block = []

    def _due_of(self, t_sample):
        """Return the instant an output of the sample taken at ``t_sample`` is due."""
        return t_sample + self.cfg.tau_over_t_at(t_sample) * self.cfg.period

    def _take_wall(self, j, d):
        """
        Wall clock (under the lock): an output arrived.

        Latched release: one due later than the plant has integrated waits for its instant
        (the ticker applies it exactly then); otherwise it is late, and is applied now, or
        with the ``newest`` policy skipped once its successor is due (a hold would have been
        overwritten by then).
        """
        due = self._due_of(d['t_sample'])
        if self.latched and due > self.plant.t:
            self.due.append((due, j, d['y']))
            self.due.sort()
            return
        t = self._wall_problem_time()
        if self.latched:
            self.arrived_late += 1
            self._apply_due(t)            # those due before it first, in their order
        if t > due + 0.5 * self.cfg.period:
            self.late_outputs += 1
            if self.newest_only and t >= due + self.cfg.period:
                self.skipped_stale += 1
                return
        self._advance(t)
        self._apply(j, d['y'], t)

    def _poll_outputs(self):
        """Latched (ticker, under the lock): take every output that has arrived."""
        for data, _ in take_all(self.sub_out):
            try:
                d = unpack_raw(data)
                j = int(d['j'])
            except (ValueError, KeyError):        # CdrError is a ValueError
                continue
            if j <= self.held_j or any(k == j for _, k, _ in self.due):
                self.duplicates += 1
                continue
            self.outputs_received += 1
            self._take_wall(j, d)

    def _apply_due(self, t):
        """Latched release (under the lock): apply every output due by ``t`` at its instant."""
        while self.due and self.due[0][0] <= t:
            due, j, y = self.due.pop(0)
            if j <= self.held_j:
                continue
            self._advance(due)
            self._apply(j, y, max(due, self.plant.t))

    def _apply(self, j, y, t):
        self.plant.release(y)
        self.held_j = j
        self.pub_applied.publish(self.raw_applied.pack((j, y, t, self.applied_seq), t))
        self.applied_seq += 1

    def _advance(self, t):
        if t > self.plant.t:
            self.plant.advance_to(t)

    def publish_status(self, state, **extra):
        self.flush_block()
        msg = String()
        if self.lockstep:
            extra['clocks'] = self.clocks
        else:
            extra.update(late_outputs=self.late_outputs, skipped_stale=self.skipped_stale,
                         arrived_late=self.arrived_late)
        if state in tp.PLANT_FINAL:
            extra.update(self.cpu.report())
        msg.data = status_json(state=state, node=tp.PLANT, run_id=self.run_id, t=self.plant.t,
                               last_state_seq=self.seq - 1, last_applied_seq=self.applied_seq - 1,
                               outputs_received=self.outputs_received,
                               samples=self.samples_flagged, **extra)
        self.pub_status.publish(msg)

    def publish_diag(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus()
        st.name = tp.PLANT
        st.hardware_id = 'analog'
        st.level = DiagnosticStatus.ERROR if self.overloaded else DiagnosticStatus.OK
        st.message = 'OVERLOAD' if self.overloaded else 'running'
        vals = {'problem_time': self.plant.t, 'states_published': self.seq,
                'outputs_applied': self.applied_seq, 'overload': int(self.overloaded),
                'duplicates_dropped': self.duplicates, 'nonfinite': int(self.nonfinite)}
        if self.state_rate_cap is not None:
            vals['state_rate_cap_per_wall_s'] = self.state_rate_cap
        if self.t0_wall is not None:
            el = time.monotonic() - self.t0_wall
            if el > 0:
                vals['state_rate_per_wall_s'] = self.seq / el
            vals['late_ticks'] = self.late_ticks
            vals['late_outputs'] = self.late_outputs
            vals['skipped_stale'] = self.skipped_stale
            vals['arrived_late'] = self.arrived_late
        st.values = [KeyValue(key=k, value=repr(v)) for k, v in vals.items()]
        arr.status = [st]
        self.pub_diag.publish(arr)

    def flush_publishers(self, timeout=5.0):
        """Let the last messages reach every matched reader before the process exits."""
        from rclpy.duration import Duration
        end = time.monotonic() + timeout
        for pub in (self.pub_state, self.pub_applied, self.pub_status, self.pub_diag,
                    self.pub_clock):
            left = end - time.monotonic()
            if pub is not None and left > 0:
                pub.wait_for_all_acked(Duration(seconds=left))

    # ---- start-up ----------------------------------------------------------------------
    def wait_for_peers(self, ex):
        # lockstep: the computer and the recorder read the blocks; wall: the computer the
        # states, the recorder the blocks
        need = 2 if self.wait_for_recorder and self.lockstep else 1
        deadline = time.monotonic() + self.startup_timeout
        self.waiting = f'peers at start ({tp.COMPUTER}, {tp.RECORDER})'
        while True:
            ok = (self.pub_state.get_subscription_count() >= need
                  and (self.lockstep or not self.wait_for_recorder
                       or self.pub_block.get_subscription_count() >= 1)
                  and self.sub_out.get_publisher_count() >= 1 and self.recorder_ready
                  and self.computer_ready
                  and (self.sub_guard is None or self.sub_guard.get_publisher_count() >= 1))
            if self.wait_for_recorder:
                ok = ok and all(p.get_subscription_count() >= 1 for p in
                                (self.pub_applied, self.pub_status, self.pub_diag)
                                + ((self.pub_clock,) if self.pub_clock else ()))
            if ok:
                self.waiting = None
                return
            if time.monotonic() > deadline:
                raise PeerTimeout('digital computer or recorder not found within '
                                  f'{self.startup_timeout:g} s')
            ex.spin_once(timeout_sec=0.02)

    # ---- lockstep ----------------------------------------------------------------------
    def run_lockstep(self, ex):
        """Advance problem time only when every output due by then has arrived."""
        run, cfg = self.run, self.cfg
        fs = run.fine_steps
        i_end = int(math.floor(run.t_end / cfg.period * fs + 1e-9))
        fine_t, rel_t = run.fine_time, cfg.release_time
        self.cpu.start()
        self.publish_status('started', clock='lockstep', config=run.digest())
        i, sampled = 0, 0
        while True:
            t = self.plant.t
            if t == fine_t(i):
                is_sample = i % fs == 0
                if is_sample and i:
                    self.wait_guard(ex, i // fs - 1)
                    if self.guard_stop is not None:
                        break                 # the guard's ALARM on the sample before
                self.wait_window(ex)
                if self.publish_state(i // fs if is_sample else -1):
                    return self.stop_overload()
                if is_sample:
                    sampled += 1
            while self.next_release < sampled and rel_t(self.next_release) <= t:
                j = self.next_release
                self._apply(j, self.wait_output(ex, j), t)
                self.next_release = j + 1
            if t == fine_t(i) and i >= i_end:
                break
            t_next = fine_t(i + 1)
            if self.next_release < sampled and rel_t(self.next_release) < t_next:
                t_next = rel_t(self.next_release)
            self.plant.advance_to(t_next)
            if t_next == fine_t(i + 1):
                i += 1
            if self.seq % 64 == 0:
                ex.spin_once(timeout_sec=0)
        # outputs of samples whose release falls after the end: wait for them (not applied),
        # so the recording of a lockstep run is the same every time
        for j in range(self.next_release, sampled):
            self.wait_output(ex, j)
            self.next_release = j + 1
        self.wait_guard(ex, sampled - 1)
        self.waiting = None
        return self.end_run('lockstep')

    def end_run(self, clock):
        """Report the end of the run (done, or stopped by the guard's ALARM)."""
        self.finished = True
        self.publish_diag()
        if self.guard_stop is not None:
            j, t = self.guard_stop
            self.get_logger().warning(f'stopped by the stability guard (ALARM on sample {j} '
                                      f'at t = {t:.6g})')
            self.publish_status('guard_stop', clock=clock, alarm_j=j, alarm_t=t)
            return exits.EXIT_GUARD_STOP
        self.publish_status('done', clock=clock)
        return EXIT_DONE

    def wait_window(self, ex):
        """
        Lockstep: publish state ``seq`` only within the window of what the peers have taken.

        The recorder must have taken every state up to ``seq - LOCKSTEP_WINDOW``, and the
        computer's outputs and the plant's applied inputs up to that many back, and the
        computer must have answered a sample state at most ``LOCKSTEP_WINDOW`` states back,
        so no queue of the run ever holds more than the window (the history depth is twice
        it): nothing can be dropped, whatever the load.  The outputs count too: a recorder
        that rematched the plant after a stop but not yet the computer would otherwise lose
        every output past the computer's history while the run went on.  Waits as long as it
        takes (the supervisor's watchdog decides when a peer has stopped making progress).
        """
        w = tp.LOCKSTEP_WINDOW
        while True:
            if self.wait_for_recorder and self.seq - self.recorder_taken > w:
                self.waiting = (f'{tp.RECORDER} (took state {self.recorder_taken}, '
                                f'plant at {self.seq}; its {tp.ACK} writers matched: '
                                f'{self.sub_ack.get_publisher_count()})')
            elif self.wait_for_recorder and self.clocks - self.clock_taken > w:
                self.waiting = (f'{tp.RECORDER} (took {self.clock_taken} of {tp.CLOCK}, '
                                f'plant at {self.clocks})')
            elif self.wait_for_recorder and self.outputs_received - self.outputs_taken > w:
                self.waiting = (f'{tp.RECORDER} (took {self.outputs_taken} of {tp.OUTPUT}, '
                                f'plant received {self.outputs_received})')
            elif self.wait_for_recorder and self.applied_seq - self.applied_taken > w:
                self.waiting = (f'{tp.RECORDER} (took {self.applied_taken} of {tp.APPLIED}, '
                                f'plant applied {self.applied_seq})')
            elif self.seq - self.answered_seq > w:
                self.waiting = (f'{tp.COMPUTER} (answered state {self.answered_seq}, plant at '
                                f'{self.seq})')
            else:
                self.waiting = None
                return
            self.flush_block()
            ex.spin_once(timeout_sec=0.05)

    def wait_output(self, ex, j):
        """Lockstep: the output of sample ``j`` (waits as long as it takes, see wait_window)."""
        if j not in self.received:
            self.flush_block()
            self.waiting = f'{tp.COMPUTER} (output of sample {j})'
            while j not in self.received:
                ex.spin_once(timeout_sec=0.05)
            self.waiting = None
        return self.received.pop(j)

    def stop_overload(self):
        self.finished = True
        xs = self.plant.measured()
        x = dict(zip(self.state_names, xs))
        where = ', '.join(f'{k} = {v:.4g}' for k, v in x.items())
        i = self.cfg.model.beyond(xs, self.limits)
        limit = ('a non-finite state' if i is None else
                 f'limit of {self.state_names[i]}: {self.limits[i]:g}')
        if self.interlock is not None:
            self.get_logger().error(f'FORCE LIMIT at t = {self.plant.t:.6g}: measured force '
                                    f"{self.interlock:.4g} beyond the rig's limit "
                                    f'{self.rig.force_limit:g}; stopping')
        else:
            self.get_logger().error(f'OVERLOAD at t = {self.plant.t:.6g}: {where} '
                                    f'({limit}); stopping')
        self.publish_diag()
        extra = {} if self.interlock is None else {'reason': 'force_limit',
                                                   'force': self.interlock}
        self.publish_status('overload', x=x, **extra)
        return EXIT_OVERLOAD

    # ---- wall clock --------------------------------------------------------------------
    def _wall_problem_time(self):
        return (time.monotonic() - self.t0_wall) * self.run.time_scale

    def run_wall(self, ex):
        run, cfg = self.run, self.cfg
        h_wall = cfg.period / run.fine_steps / run.time_scale
        if 1.0 / h_wall > self.max_state_rate:
            h_wall = 1.0 / self.max_state_rate
            self.state_rate_cap = self.max_state_rate
            self.get_logger().warning(
                f'state rate capped at {self.max_state_rate:g} per wall second '
                f'(asked {run.fine_steps / (cfg.period / run.time_scale):.0f})')
        # a block every WALL_BLOCK_SECONDS of wall time (at least one state, at most BLOCK_ROWS)
        self.block_rows = min(tp.BLOCK_ROWS, max(1, round(tp.WALL_BLOCK_SECONDS / h_wall)))
        make_process_realtime()
        # the first exact steps (matrix exponentials) and numpy's first calls cost
        # milliseconds: paid on a spare plant now, not by the run's first steps
        spare = AnalogPlant(cfg)
        for k in range(1, 4 * run.fine_steps + 1):
            spare.advance_to(k * h_wall * run.time_scale)
            spare.release(0.0)
            spare.measured(), spare.applied_moment()
        quiet_memory()
        self.cpu.start()
        self.t0_wall = time.monotonic()
        self.publish_state(0)
        self.publish_status('started', clock='wall', time_scale=run.time_scale,
                            config=run.digest())
        self.result = None
        # the live diagnostics from the executor (the loop below), not the ticker
        diag_timer(self, lambda: self.result is None and self.publish_diag())

        def ticker():
            # fine-step publication on absolute deadlines (the integration itself is exact
            # to the instant of each publication or input arrival)
            make_thread_realtime()
            k = 0
            while self.result is None and rclpy.ok():
                k += 1
                deadline = self.t0_wall + k * h_wall
                delay = deadline - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif -delay > h_wall:
                    # the machine did not sustain this step: skip the missed ticks rather
                    # than publish a burst (the realised rate is reported on /diagnostics)
                    self.late_ticks += 1
                    k = int((time.monotonic() - self.t0_wall) / h_wall)
                with self.lock:
                    if self.result is not None:
                        return
                    t = min(self._wall_problem_time(), run.t_end)
                    if self.io_node is not None:
                        self._poll_outputs()
                    self._apply_due(t)
                    self._advance(t)
                    if self.publish_state(-1):
                        self.result = self.stop_overload()
                        return
                    if t >= run.t_end or self.guard_stop is not None:
                        self.result = self.end_run('wall')
                        return

        th = threading.Thread(target=ticker, name='analog-ticker', daemon=True)
        th.start()
        while self.result is None and th.is_alive():
            ex.spin_once(timeout_sec=0.1)
        th.join(timeout=5.0)
        if self.io_node is not None:
            self.io_node.destroy_node()
            self.io_node = None
        return self.result if self.result is not None else 1


def _run(node, ex):
    node.wait_for_peers(ex)
    code = node.run_lockstep(ex) if node.run.clock == 'lockstep' else node.run_wall(ex)
    node.flush_publishers()
    return code


def main(args=None):
    return run_node(tp.PLANT, AnalogPlantNode, args, run=_run, errors={PeerTimeout: EXIT_PEER})


if __name__ == '__main__':
    sys.exit(main())
