"""
Stability-guard node: the loop's stability judged live, sample by sample.

It takes every digital output (the sampled Q, alpha and the computed m of sample j, its
instant) and every applied acknowledgement of the plant, and publishes the verdict of
:class:`compensators.guard.StabilityGuard` on sample j on ``/guard/status`` (a JointState of
``hybrid_common.topics.GUARD_FIELDS``) and on ``/diagnostics`` (status ``stability_guard``:
OK, WARN or ERROR for ALARM, with its values as key/value pairs).  All numerics are in
``compensators``.

In lockstep the timing is exact by construction, so the guard uses the configured period and
delay and its verdicts are deterministic; the plant does not publish sample j + 1 before the
verdict on sample j is in (the guard is part of the barrier).  In wall mode the guard runs
beside the loop on the realised timing and never delays it.  With the ``stop`` policy the
plant itself reads the verdicts and ends the run at the first ALARM; with a fallback policy the
verdicts name the compensator to switch to (``switch_to``) and the computer follows them.  The
model is the design in use: an adaptive computer's outputs carry their advance.  A wall run
may ask for a verdict on every k-th sample only (``guard_every``); the others feed its
windows.  When
the computer's final
report is in and every output it counted has been judged, the guard publishes its own final
report (``reports``) on ``/run/status``.
"""

import json
import math
import sys
import time

from compensators.guard import GuardSettings, LEVELS, StabilityGuard
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hybrid_common import topics as tp
from hybrid_common.exits import EXIT_BAD_PARAM
from hybrid_common.progress import ProgressReporter
from hybrid_common.ros import (declare_run_config, DIAG_QOS, exit_when_done_alone, LATCHED_QOS,
                               LOOP_QOS, LoopNode, pack, run_node, status_json, unpack)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

#: seconds a wall-clock guard waits for outputs still in flight after the computer's final
_FINAL_WAIT = 2.0


class StabilityGuardNode(LoopNode):
    """The guard: verdicts on every sample, published and recorded."""

    def __init__(self):
        super().__init__(tp.GUARD)
        self.watch_matches()
        self.run, self.run_id, progress = declare_run_config(self)
        self.cfg = self.run.loop
        self.state_names = self.cfg.model.states
        lockstep = self.run.clock == 'lockstep'
        policy = self.run.guard_policy
        self.table = self.run.compensators
        self.guard = StabilityGuard(self.cfg, GuardSettings.for_clock(self.run.clock),
                                    nominal_timing=lockstep, compensators=self.table,
                                    auto=policy is not None and policy.auto)
        self.guard.warm_up()              # numpy's first calls are slow: pay before the run
        self.adaptive = self.run.adaptation.active
        self.every = self.run.guard_every
        self.noted = 0
        self.announced = None
        self.pub_status = self.create_publisher(JointState, tp.GUARD_STATUS, LOOP_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, tp.DIAGNOSTICS, DIAG_QOS)
        self.pub_run = self.create_publisher(String, tp.STATUS, LATCHED_QOS)
        self.create_subscription(JointState, tp.OUTPUT, self.on_output, LOOP_QOS)
        self.create_subscription(JointState, tp.APPLIED, self.on_applied, LOOP_QOS)
        self.create_subscription(String, tp.STATUS, self.on_status, LATCHED_QOS)
        self.next_j = 0
        self.seq = 0
        self.levels = dict.fromkeys(LEVELS, 0)
        self.first = {}
        self.compute_s = []
        self.latency_s = []
        self.expected = None
        self.expected_at = None
        self.finished = False
        self.create_timer(0.1, self.check_final)
        self.progress = ProgressReporter(progress, lambda: (self.seq, None))
        exit_when_done_alone(self, lambda: self.finished)

    def on_applied(self, msg):
        d = unpack(msg)
        self.guard.add_applied(int(d['j']), d['t_applied'])

    def on_output(self, msg):
        d = unpack(msg)
        j = int(d['j'])
        if j < self.next_j:
            return                        # sent again after a rematch
        self.next_j = j + 1
        if j % self.every:                # judged every k-th sample only (guard_every)
            self.guard.note_sample(j, d['t_sample'], [d[k] for k in self.state_names], d['m'],
                                   int(d['compensator']),
                                   d['advance'] if self.adaptive else None)
            self.noted += 1
            return
        t0, c0 = time.perf_counter(), time.thread_time()
        r = self.guard.add_state(j, d['t_sample'], [d[k] for k in self.state_names], d['m'],
                                 int(d['compensator']), d['advance'] if self.adaptive else None)
        self.compute_s.append(time.thread_time() - c0)        # CPU time of the judgement
        self.latency_s.append(time.perf_counter() - t0)       # and the wall time it took
        self.levels[r.level] += 1
        self.first.setdefault(r.level, r.t)
        vals = (j, r.t, LEVELS.index(r.level), r.mq, r.ma, r.period, r.delay, r.delay_spread,
                r.predicted_radius, r.margin,
                -1.0 if r.identified_radius is None else r.identified_radius,
                -1.0 if r.residual is None else r.residual, self.seq, r.compensator,
                -1 if r.switch_to is None else r.switch_to,
                0.0 if r.advance is None else r.advance, r.delay_se)
        self.pub_status.publish(pack(tp.GUARD_FIELDS, vals, r.t))
        self.seq += 1
        self.publish_diag(r)
        if r.level == 'ALARM' and self.levels['ALARM'] == 1:
            self.get_logger().warning(f'ALARM at t = {r.t:.6g} (sample {j}, '
                                      f'{self.guard.base.at(r.t).short_label}): '
                                      + '; '.join(r.reasons))
        if r.switch_to is not None and r.switch_to != self.announced:
            self.announced = r.switch_to
            self.get_logger().warning(f'fallback: the computer is to switch from '
                                      f'{self.table[r.compensator].spec} to '
                                      f'{self.table[r.switch_to].spec} after sample {j}')

    def publish_diag(self, r):
        st = DiagnosticStatus(name=tp.GUARD, hardware_id=self.run_id,
                              message=r.level + (': ' + '; '.join(r.reasons) if r.reasons
                                                 else ''))
        st.level = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                    'ALARM': DiagnosticStatus.ERROR}[r.level]
        for k, v in r.to_dict().items():
            if k != 'reasons':
                st.values.append(KeyValue(key=k, value=str(v)))
        arr = DiagnosticArray()
        arr.header.stamp.sec, arr.header.stamp.nanosec = tp.to_stamp(r.t)
        arr.status.append(st)
        self.pub_diag.publish(arr)

    def on_status(self, msg):
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        if tp.is_computer_final(st) and self.expected is None:
            self.expected = int(st.get('outputs', 0))
            self.expected_at = time.monotonic()
            self.check_final()

    def check_final(self):
        if self.finished or self.expected is None:
            return
        lockstep = self.run.clock == 'lockstep'
        waited = time.monotonic() - self.expected_at
        if self.next_j >= self.expected or (not lockstep and waited > _FINAL_WAIT):
            self.finished = True
            self.pub_run.publish(String(data=status_json(
                state='final', node=tp.GUARD, run_id=self.run_id, reports=self.seq,
                every=self.every, noted=self.noted,
                levels=self.levels, first=self.first, **_percentiles('compute', self.compute_s),
                compute_top=sorted(((round(c, 6), k) for k, c in enumerate(self.compute_s)),
                                   reverse=True)[:5],
                **_percentiles('latency', self.latency_s))))


def _percentiles(name, values):
    v = sorted(values) or [0.0]
    return {f'{name}_p50': v[len(v) // 2],
            f'{name}_p99': v[min(len(v) - 1, math.ceil(0.99 * len(v)) - 1)]}


def main(args=None):
    # a guard setting out of range is a ValueError of compensators.guard: a bad parameter
    return run_node(tp.GUARD, StabilityGuardNode, args, errors={ValueError: EXIT_BAD_PARAM})


if __name__ == '__main__':
    sys.exit(main())
