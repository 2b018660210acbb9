"""
Digital-computer node: timer sampling, compensated output, timer-driven release delay.

In ``lockstep`` the sample instants and the delay are problem time: each sample state the
plant flags (the sample rows of its state blocks, ``/plant/states``) is computed and its output
is published stamped with its release instant jT + tau, which the plant applies exactly then.
In ``wall`` a real-time frame thread samples the latest state every T (wall T / time scale,
absolute deadlines) and releases each output tau after the instant the sampled state was
published (its DDS source timestamp: the state a frame finds is up to a fine step old, and the
delay from the sample is what the model calls tau; a state older than that, a stale one, is
not made up for: its age stays in the realised delay); the node measures what it realised
(period, delay, overruns, missed and stale samples) and publishes it on /diagnostics.

With a guard fallback policy the computer follows the guard's verdicts: a verdict naming a
compensator to switch to (``switch_to``) takes effect at the next sample the computer takes
(:meth:`compensators.sim.DigitalComputer.switch`, bumpless), every output carries the index of
the law that computed it, and the switch is announced on /run/status (``state: switch``).  In
lockstep sample j + 1 is computed only once the verdict on sample j is in, so a guarded run
with a fallback is deterministic and equals :func:`compensators.guard.simulate_guarded`.

A tau schedule moves the delay in both clocks: lockstep releases output j at
(j + tau/T at jT) T, the frame thread tau(t) after the sampled state's instant.  The computer
estimates the realised period and delay over its window (from its own sample and release
instants) and publishes the estimate on /diagnostics; an adaptive computer
(``adapt`` match or model) re-designs its law from it every window, bumplessly, announces
each change on /run/status (``state: redesign``) and stamps every output with the advance
that computed it, which the guard's model takes.
"""

import collections
import heapq
import json
import math
import sys
import threading
import time

from compensators.sim import DigitalComputer
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_common import topics as tp
from hybrid_common.exits import EXIT_DONE, EXIT_SIGNAL
from hybrid_common.progress import ProgressReporter
from hybrid_common.ros import (CpuMeter, declare_run_config, DIAG_QOS, diag_timer,
                               exit_when_done_alone, LATCHED_QOS, LOOP_QOS, loop_reader_qos,
                               LoopNode, make_process_realtime, make_thread_realtime,
                               quiet_memory, RawPacker, run_node, status_json, take_all,
                               unpack_raw)
import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

_GUARD_J = tp.GUARD_FIELDS.index('j')
#: the live diagnostics' statistics cover this many recent samples (the final report all)
_LIVE_WINDOW = 1000
_GUARD_SWITCH = tp.GUARD_FIELDS.index('switch_to')


class DigitalComputerNode(LoopNode):
    """The computer: m_j from the latest state, filter, delayed release."""

    def __init__(self):
        super().__init__(tp.COMPUTER)
        self.watch_matches()
        self.run, self.run_id, progress = declare_run_config(self)
        self.cfg = self.run.loop
        self.table = self.run.compensators
        self.computer = DigitalComputer(self.cfg, self.table, self.run.adaptation)
        self.designs_seen = 0
        self.state_names = self.cfg.model.states
        self.out_layout = tp.output_fields(self.state_names)
        self.state_layout = tp.state_fields(self.state_names)
        self.sample_at = self.state_layout.index('sample')
        policy = self.run.guard_policy
        self.follow_guard = policy is not None and policy.action == 'fallback'
        self.verdict_done = -1             # the newest sample the guard has judged
        self.pending = collections.deque()   # lockstep: sample states not yet computed
        self.bad_blocks = 0
        self.switches_seen = 0
        if self.follow_guard:
            self.create_subscription(JointState, tp.GUARD_STATUS, self.on_guard, LOOP_QOS)
        self.pub_out = self.create_publisher(JointState, tp.OUTPUT, LOOP_QOS)
        self.raw_out = RawPacker(self.out_layout)       # serialized without a message object
        self.raw_exc = RawPacker(tp.EXCITATION_FIELDS)
        self.pub_exc = (self.create_publisher(JointState, tp.EXCITATION, LOOP_QOS)
                        if self.cfg.excited else None)
        self.exc_seq = 0
        self.pub_diag = self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS, DIAG_QOS)
        if self.run.clock == 'lockstep':
            self.sub_state = self.create_subscription(JointState, tp.STATE_BLOCK,
                                                      self.on_block, LOOP_QOS)
            self.io_node = None
        else:
            # wall clock: the frame thread takes the newest state itself at each sample
            # instant from a depth-1 reader on a node no executor spins, so the stream of
            # fine-step states never wakes this process between samples
            self.io_node = rclpy.create_node(tp.COMPUTER + '_io',
                                             context=self.context)
            self.sub_state = self.io_node.create_subscription(
                JointState, tp.STATE, lambda m: None, loop_reader_qos(self.run, latest=True),
                raw=True)
        self.sub_status = self.create_subscription(String, tp.STATUS, self.on_status, LATCHED_QOS)
        self.pub_status = self.create_publisher(String, tp.STATUS, LATCHED_QOS)
        self.latest = None
        self.latest_seq = -1
        self.latest_sent = None
        self.used_seq = -1
        self.out_seq = 0
        self.stopped = False
        self.thread = None
        self.period_err = []
        self.realtime = False
        self.t0_wall = None
        # realised timing (problem seconds)
        self.sample_wall = []
        self.delays = []
        self.leads = []                   # latched release: how early each output left
        self.lateness = 0.0
        self.overruns = 0
        self.missed = 0
        self.stale = 0
        self.late_releases = 0
        self.duplicates = 0
        self.sample_gaps = 0
        self.finished = False
        self.progress = ProgressReporter(
            progress, lambda: (self.computer.samples + self.out_seq,
                               None if self.stopped else 'plant states'))
        self.cpu = CpuMeter()             # this process's CPU time in the run (final report)
        exit_when_done_alone(self, lambda: self.finished)

    def on_status(self, msg):
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        if tp.is_plant_final(st):
            self.finish()

    def finish(self):
        """End the run: stop the frame thread, then report the final counters once."""
        if self.finished:
            return
        self.stopped = True
        if self.thread is not None:
            self.thread.join(timeout=5.0)
        self.finished = True
        self.publish_diag()
        out = String()
        tm = self.timing()
        out.data = status_json(state='final', node=tp.COMPUTER, run_id=self.run_id,
                               last_output_seq=self.out_seq - 1,
                               **({'excitations': self.exc_seq} if self.cfg.excited else {}),
                               **{k: tm[k] for k in ('outputs', 'samples', 'overruns', 'missed',
                                                     'stale', 'late_releases', 'sample_gaps',
                                                     'duplicates_dropped', 'designs', 'redesigns',
                                                     'redesign_p50', 'redesign_p99',
                                                     'redesign_max') if k in tm},
                               **self.cpu.report())
        self.pub_status.publish(out)

    def on_guard(self, msg):
        """Take a verdict: note that its sample is judged, and follow a fallback's choice."""
        j = int(msg.position[_GUARD_J])
        to = int(msg.position[_GUARD_SWITCH])
        if to >= 0 and to != self.computer.active:
            self.computer.switch(to)
        self.verdict_done = max(self.verdict_done, j)
        self._compute_pending()

    def _announce_switch(self, j, t):
        """Log and publish a switch the last computation made (sample ``j`` at time ``t``)."""
        if self.switches_seen == len(self.computer.switches):
            return
        _, a, b = self.computer.switches[-1]
        self.switches_seen = len(self.computer.switches)
        self.get_logger().warning(f'switched from {self.table[a].spec} to {self.table[b].spec} '
                                  f'at sample {j}, t = {t:.6g} (stability guard fallback)')
        self.pub_status.publish(String(data=status_json(
            state='switch', node=tp.COMPUTER, run_id=self.run_id, j=j, t=t,
            from_compensator=self.table[a].spec, to_compensator=self.table[b].spec)))

    def _announce_design(self):
        """Log and publish the design changes the last computation made."""
        designs = self.computer.designs
        while self.designs_seen < len(designs):
            d = designs[self.designs_seen]
            self.designs_seen += 1
            self.get_logger().info(f're-designed ({self.run.adapt}) at sample {d.j}, '
                                   f't = {d.t:.6g}: advance {d.old:.4g} -> {d.new:.4g}, '
                                   f'predicted largest |z| {d.predicted_radius:.4f}')
            self.pub_status.publish(String(data=status_json(
                state='redesign', node=tp.COMPUTER, run_id=self.run_id, mode=self.run.adapt,
                **d.to_dict())))

    def _wait_outputs_matched(self):
        deadline = time.monotonic() + 10.0
        need = 3 if self.run.guard else 2         # plant, recorder (and the guard)
        while self.pub_out.get_subscription_count() < need and time.monotonic() < deadline:
            time.sleep(0.005)

    def on_block(self, msg):
        """Lockstep: take the sample states of a block of plant states (skip the fine steps)."""
        if self.stopped:
            return
        names, pos = tuple(msg.name), msg.position
        n = len(names)
        if names != self.state_layout or len(pos) % n:
            self.bad_blocks += 1
            if self.bad_blocks == 1:
                self.get_logger().error(f'a block on {tp.STATE_BLOCK} is not in the plant state '
                                        'layout; ignored')
            return
        if self.cpu.t0 is None:
            self.cpu.start()
        at = self.sample_at
        for r in range(0, len(pos), n):
            if pos[r + at] >= 0:
                self.pending.append(dict(zip(names, pos[r:r + n])))
        self._compute_pending()

    def _compute_pending(self):
        """Lockstep: compute the sample states received, in order, as far as allowed."""
        while self.pending and not self.stopped:
            d = self.pending[0]
            j = int(d['sample'])
            nxt = self.computer.samples
            if j < nxt:
                self.duplicates += 1          # history sent again after a rematch
                self.pending.popleft()
                continue
            if self.follow_guard and self.verdict_done < j - 1:
                return                        # the verdict on sample j - 1 first (deterministic)
            self.pending.popleft()
            if j > nxt:
                self.sample_gaps += j - nxt   # cannot happen within the lockstep window
                self.get_logger().error(f'sample states {nxt}..{j - 1} never arrived')
            if self.out_seq == 0:
                self._wait_outputs_matched()
            m, y = self.computer.compute([d[k] for k in self.state_names], d['u'], d['t'], j)
            t_rel = self.cfg.release_time(j)
            self.computer.released(d['t'], t_rel)
            self._publish(j, y, m, d, d['t'], t_rel, self.computer.active,
                          self.computer.advance)
            self._announce_switch(j, d['t'])
            self._announce_design()

    def start_wall(self):
        """Start the frame thread (wall clock), the rest of the process real-time too."""
        make_process_realtime()
        # numpy's first calls and the first diagnostics message (which loads and sizes what
        # its publication needs) cost milliseconds each: paid now, not by the first frames
        spare = DigitalComputer(self.cfg, self.table, self.run.adaptation)
        x0 = tuple(float(v) for v in self.cfg.x0)
        for j in range(2 * self.run.adapt_window + 2):
            t = self.cfg.sample_time(j)
            spare.compute(x0, 0.0, t)
            spare.released(t, self.cfg.release_time(j))
        np.percentile(np.arange(8.0), [50.0, 99.0])   # the diagnostics' statistics, once
        self.publish_diag()
        diag_timer(self, self._live_diag)        # from the executor, not the frame thread
        quiet_memory()
        self.thread = threading.Thread(target=self._wall_loop, name='sampler', daemon=True)
        self.thread.start()

    def _say_ready(self):
        """
        Wall clock: once this reader has the plant's states, tell the plant it may start.

        The plant's own view (its writer matched this reader) can come before this reader's,
        and this process also waits for its outputs' readers: a plant that started on its own
        view ran up to 31 samples on its initial input before the first was taken (2 ms,
        measured), and the samples were numbered from the computer's start, not the plant's.
        """
        deadline = time.monotonic() + 10.0
        while (self.sub_state.get_publisher_count() < 1 and not self.stopped
               and time.monotonic() < deadline):
            time.sleep(0.002)
        out = String()
        out.data = status_json(state='ready', node=tp.COMPUTER, run_id=self.run_id)
        self.pub_status.publish(out)

    def _take_latest(self):
        """Newest state from the depth-1 reader (None if nothing new)."""
        taken = take_all(self.sub_state)
        if not taken:
            return None
        got, meta = taken[-1]
        try:
            d = unpack_raw(got)
            seq = int(d['seq'])
        except (ValueError, KeyError):          # CdrError is a ValueError
            return None
        self.latest, self.latest_seq = d, seq
        self.latest_sent = meta.get('source_timestamp') if isinstance(meta, dict) else None
        return got

    def _age(self, most):
        """
        Wall seconds since the newest state was published, if at most ``most``; else 0.

        From the DDS source timestamp (the publisher's system clock).  Only the age a fresh
        state can have (the fine step it was published in) is made up for: an older state
        (stale: the stream stopped, the link is down) or one from a host whose clock
        disagrees counts as 0.
        """
        sent = self.latest_sent
        if not sent:
            return 0.0
        age = (time.time_ns() - sent) * 1e-9
        return age if 0.0 <= age <= most else 0.0

    def _publish(self, j, y, m, d, t_sample, t_rel, law, advance, late=0.0):
        x = tuple(d[k] for k in self.state_names)
        self.pub_out.publish(self.raw_out.pack((j, y, m) + x + (
            d['u'], t_sample, self.out_seq, d['seq'], law, advance, late), t_rel))
        self.out_seq += 1
        if self.pub_exc is not None:      # the excitation at the instant the law used
            self.pub_exc.publish(self.raw_exc.pack((
                j, t_sample, self.cfg.excitation_at(t_sample), self.exc_seq), t_sample))
            self.exc_seq += 1

    def _wall_loop(self):
        """
        Run the computer's real-time frame: sample every T, release tau after each sample.

        Deadlines are absolute (start + j T and start + j T + tau in wall seconds), so the
        schedule never drifts; a frame that starts late is counted as an overrun.
        """
        self._wait_outputs_matched()
        self.realtime = make_thread_realtime()
        self._say_ready()
        while self.latest is None and not self.stopped and rclpy.ok():
            # the plant's first state starts the frame: polled finely, so that it is the state
            # at t = 0 and not the next fine step's (a 1 ms poll took the plant's sample 1 as
            # frame 0 in 2 of 10 runs at 2 ms, fine steps 1 ms apart)
            self._take_latest()
            time.sleep(0.0002)
        scale, period = self.run.time_scale, self.cfg.period
        t_wall = period / scale
        # frame j half a fine step after the plant published sample j's state: the state has
        # had that long to arrive, and the next fine step's is still half a step away
        h_wall = t_wall / self.run.fine_steps
        start = time.monotonic() - self._age(h_wall) + 0.5 * h_wall
        self.cpu.start()
        self.t0_wall = start
        if self.latest is not None:
            # the plant's samples that went by before the first state was taken ran on the
            # initial input: frames missed, said (the frames count from here, sample 0)
            late = int(math.floor(self.latest['t'] / period + 1e-9))
            if late > 0:
                self.missed += late
                self.get_logger().error(f'the first state taken was of sample {late}: samples '
                                        f'0..{late - 1} ran on the initial input (missed)')
        events = [(start, 0, 'sample', 0)]         # (deadline, order, kind, payload)
        order = 1
        while not self.stopped and rclpy.ok():
            deadline, _, kind, payload = heapq.heappop(events)
            delay = deadline - time.monotonic()
            while delay > 0 and not self.stopped:
                time.sleep(min(delay, 0.05))
                delay = deadline - time.monotonic()
            if self.stopped:
                break
            now = time.monotonic()
            if kind == 'sample':
                j = payload
                res = self._sample(j, now, deadline)
                # next frame: the next one whose deadline has not passed; frames whose whole
                # period went by unsampled are skipped (counted once each as missed), never run
                # back to back from one stale state
                nxt = max(j + 1, int((now - start) / t_wall) + 1)
                self.missed += nxt - (j + 1)
                heapq.heappush(events, (start + nxt * t_wall, order, 'sample', nxt))
                order += 1
                if res is not None and self.run.release == 'latched':
                    self._send_latched(*res)
                elif res is not None:
                    # tau (at the sample's problem time) after the sampled state's instant
                    due = res[5] + self.cfg.tau_over_t_at(res[4]) * t_wall
                    if due <= time.monotonic():
                        self._release(*res)
                    else:
                        heapq.heappush(events, (due, order, 'release', res))
                        order += 1
            else:
                self._release(*payload, now)

    def _sample(self, j, now, deadline):
        period = self.cfg.period
        scale = self.run.time_scale
        if now - deadline > 0.5 * period / scale:
            self.overruns += 1
        if self.sample_wall:
            self.period_err.append(abs((now - self.sample_wall[-1]) * scale - period))
        self.sample_wall.append(now)
        self._take_latest()
        sampled = now - self._age(1.5 * period / scale / self.run.fine_steps)
        d = self.latest
        seq = self.latest_seq
        if d is None:
            return None
        if seq == self.used_seq:
            self.stale += 1
        self.used_seq = seq
        m, y = self.computer.compute([d[k] for k in self.state_names], d['u'], d['t'], j)
        self._announce_switch(j, d['t'])
        self._announce_design()
        self.lateness = (now - deadline) * scale
        return (j, y, m, d, d['t'], sampled, self.computer.active, self.computer.advance)

    def _send_latched(self, j, y, m, d, t_sample, sample_wall, law, advance):
        """Send an output at once, stamped with its due instant, for the plant to latch."""
        t_due = t_sample + self.cfg.tau_over_t_at(t_sample) * self.cfg.period
        # how early it leaves: the slack the link and the plant have (problem seconds)
        self.leads.append((sample_wall - time.monotonic()) * self.run.time_scale +
                          (t_due - t_sample))
        self.computer.released(t_sample, t_due)
        self._publish(j, y, m, d, t_sample, t_due, law, advance, self.lateness)

    def _release(self, j, y, m, d, t_sample, sample_wall, law, advance, now=None):
        now = time.monotonic() if now is None else now
        delay = (now - sample_wall) * self.run.time_scale
        self.delays.append(delay)
        if delay > (self.cfg.tau_over_t_at(t_sample) + 0.5) * self.cfg.period:
            self.late_releases += 1
        self.computer.released(t_sample, t_sample + delay)
        self._publish(j, y, m, d, t_sample, t_sample + delay, law, advance, self.lateness)

    def timing(self, recent=None):
        """
        Realised timing in problem seconds (wall clock) as a dict.

        ``recent``: the statistics of the last that many samples only (what the live
        diagnostics show every ``DIAG_PERIOD``, at a cost that does not grow with the
        run); None: of the whole run (the final report).
        """
        out = {'samples': self.computer.samples, 'outputs': self.out_seq,
               'duplicates_dropped': self.duplicates, 'sample_gaps': self.sample_gaps}
        if self.bad_blocks:
            out['bad_blocks'] = self.bad_blocks
        est = self.computer.estimate        # the live estimate over the computer's window
        if est is not None:
            out.update(delay_estimate=est.delay, delay_estimate_se=est.delay_se,
                       period_estimate=est.period, period_estimate_se=est.period_se)
        if self.run.adaptation.active:
            out.update(advance=self.computer.advance, designs=len(self.computer.designs))
            cost = sorted(self.computer.redesign_seconds)
            if cost:                          # wall seconds per re-design, in this process
                out.update(redesigns=len(cost), redesign_p50=cost[len(cost) // 2],
                           redesign_p99=cost[min(len(cost) - 1, int(0.99 * len(cost)))],
                           redesign_max=cost[-1])
        ats = self.computer.ats
        if ats is not None:                 # ATS's live fit: its lead a1/a0 and amplitude a0
            out.update(ats_a0=ats.a[0], ats_a1=ats.a[1], ats_a2=ats.a[2],
                       ats_delay=ats.delay, ats_fits=ats.fits)
        if self.run.clock != 'wall':
            return out
        cut = slice(None) if recent is None else slice(-recent, None)
        sw = np.asarray(self.sample_wall[cut]) * self.run.time_scale
        per = np.diff(sw)
        dl = np.asarray(self.delays[cut])
        for name, v in (('period', per), ('delay', dl), ('lead', np.asarray(self.leads[cut]))):
            if v.size:
                out[f'{name}_mean'] = float(v.mean())
                out[f'{name}_p50'] = float(np.percentile(v, 50))
                out[f'{name}_p99'] = float(np.percentile(v, 99))
                out[f'{name}_max'] = float(v.max())
        if self.period_err:
            err = self.period_err[cut]
            out['period_error_p99'] = float(np.percentile(err, 99))
            out['period_error_max'] = float(np.max(err))
        out.update(overruns=self.overruns, missed=self.missed, stale=self.stale,
                   duplicates_dropped=self.duplicates, sample_gaps=self.sample_gaps,
                   realtime_thread=int(self.realtime),
                   late_releases=self.late_releases, nominal_period=self.cfg.period,
                   nominal_delay=self.cfg.tau)
        return out

    def _live_diag(self):
        if not (self.stopped or self.finished):
            self.publish_diag()

    def publish_diag(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus()
        st.name = tp.COMPUTER
        st.hardware_id = 'digital'
        tm = self.timing(recent=None if self.finished or self.stopped else _LIVE_WINDOW)
        bad = tm.get('overruns', 0) or tm.get('missed', 0)
        st.level = DiagnosticStatus.WARN if bad else DiagnosticStatus.OK
        st.message = 'overruns' if bad else ('stopped' if self.stopped else 'running')
        st.values = [KeyValue(key=k, value=repr(v)) for k, v in tm.items()]
        arr.status = [st]
        self.pub_diag.publish(arr)


def _run(node, ex):
    if node.run.clock == 'wall':
        node.start_wall()
    ex.spin()
    # spin() returns when a signal shut the context down, or when a node started without a
    # supervisor ended itself after the run
    return EXIT_DONE if node.exited_alone else EXIT_SIGNAL


def _finish(node, code):
    # stop and join the frame thread before the last report and the destruction
    node.stopped = True
    if node.thread is not None:
        node.thread.join(timeout=5.0)
    try:
        node.publish_diag()
    except RuntimeError:              # the context may already be shut down
        pass
    if node.io_node is not None:
        node.io_node.destroy_node()
    return code


def main(args=None):
    return run_node(tp.COMPUTER, DigitalComputerNode, args, run=_run, finish=_finish)


if __name__ == '__main__':
    sys.exit(main())
