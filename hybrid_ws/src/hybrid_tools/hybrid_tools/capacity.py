"""
What this machine can hold: a wall run's capacity, measured before the run starts (issue 33).

A wall run at a rate the machine cannot carry used to be discovered afterwards, as missed frames
and states lost from the recording.  Before a fast wall run starts, :func:`check_capacity`
measures the two things that decide it, on this machine and now (a virtual machine's round trip
moves by a factor of 25 within an hour, so no figure is carried over):

* the **DDS round trip** at the run's own period: two real-time processes, one message each way
  per T for :data:`PROBE_SECONDS` (:func:`probe`; its p50, p99 and the messages that never came
  back), and each process's own CPU time per round trip;
* the **plant's arithmetic** per fine step: the run's own plant stepped in this process at
  lengths that vary as a wall clock's do; and with ``--guard``, the **guard's verdict**: its
  judgement of the run's own loop, fed by the reference simulation.

From them, :func:`estimate` projects each process's share of a core: its CPU time per sample
is a multiple of the probe's CPU time per round trip (:func:`rounds_per_sample`: the executor's
turn, the middleware's threads and the copies are what both pay), plus the plant's steps and
the guard's verdicts.  The multiples are measured, not derived: whole wall runs' own CPU time
against the probe in the same sitting (2026-12-22, 2, 1.13 and 1/1024 ms, 1, 2 and 4 fine
steps, both releases, idle and beside other work: plant 0.81-1.3 rounds per sample latched,
1.27-1.5 with the ``computer`` release, computer 0.38-0.66, recorder 0.5-0.98;
``scripts/bench_realtime`` prints the projection beside each run's measured share, so a
drift of the calibration shows), taken in the middle of what was measured; runs came up to
:data:`SPREAD` above it.

The run is refused (:class:`CapacityError`) when the round trip cannot carry a message per T
(any lost, or its p99 alone beyond tau), or a real-time process would need more than
:data:`REALTIME_SHARE` of a core, or the real-time processes more than that share of the
cores, even at the low end of :data:`SPREAD` times the projection; it is warned about when
the high end would: a
real-time process beyond that share, or everything, the recorder included, with the other
processes' load measured during the probe, more than :data:`RECORD_SHARE` of the cores (beyond
it the loop sampled stale states and missed frames, and the recorder, not real-time, fell
behind).  The estimate is of the CPU and the round trip: a run it says holds can still end
``incomplete`` on a machine whose load changes after the probe, which the run reports.  Either
way the line names the figures and the highest rate the CPU projection alone would hold (the
round trip is measured at the run's rate only).

Runs slower than :data:`PROBE_BELOW` per sample are not probed: at 5 ms the loop has held with
every process under a third of a core (``docs/measured.md``); nor are runs across network
namespaces (the probe measures this host's loopback, not their link).

``python -m hybrid_tools.capacity pong|ping PERIOD SECONDS`` are the probe's two processes.
"""

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

from compensators.guard import GuardSettings, StabilityGuard
from compensators.sim import AnalogPlant, simulate
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile

from .processes import Child, DomainLock, process_state, ros_env

__all__ = ['cached_probe', 'Capacity', 'CapacityError', 'check_capacity', 'estimate',
           'MAX_PROBE_MESSAGES', 'MODES', 'PROBE_BELOW',
           'probe', 'probed', 'ProbeError', 'RECORD_SHARE', 'REALTIME_SHARE', 'rounds_per_sample',
           'send_paced', 'SPREAD', 'step_cost', 'verdict_cost']

#: wall seconds per sample below which a wall run is probed before it starts
PROBE_BELOW = 0.005
#: seconds of paced round trips in the probe
PROBE_SECONDS = 1.0
#: the share of a core (and of the cores) a real-time process may be projected to need
REALTIME_SHARE = 0.9
#: the share of the cores all the run's processes may need before the recording may fall behind
#: (1024 Hz at two fine steps is projected at about 0.7 here and lost messages in 60 s)
RECORD_SHARE = 0.6
#: what whole runs used, as multiples of their projection, from one probe to the next
#: (measured: 0.75 to 1.3, 2026-12-22): a run is refused when even the low end passes a limit,
#: warned about when the high end does
SPREAD = (0.75, 1.3)
#: the most messages the probe sends (a period far below any machine's reach is refused on
#: what they show, without building a message per nanosecond)
MAX_PROBE_MESSAGES = 20000
#: seconds without a message after which the probe's answering process stops waiting
PROBE_QUIET = 2.0
#: ``--capacity``: refuse what cannot hold, only warn, or measure nothing
MODES = ('check', 'warn', 'off')
#: the probe's topics (not the loop's: the probe shares no domain with a run anyway)
PING, PONG = '/capacity/ping', '/capacity/pong'


class CapacityError(ValueError):
    """The run asked for cannot be held on this machine (measured), or a bad mode: not run."""


class ProbeError(RuntimeError):
    """The probe's processes did not give their figures (the machine, not the input)."""


class Capacity:
    """
    A run's projected load and what decides it (the result of :func:`estimate`).

    Attributes
    ----------
    period, tau : float
        The run's wall seconds per sample and its delay in wall seconds.
    rtt : dict
        The probe's round trip at that period: ``p50``, ``p99``, ``max`` (s), ``sent``, ``lost``.
    shares : dict
        Each process's projected share of a core (``analog_plant``, ``digital_computer``,
        ``stability_guard`` when guarded, ``hybrid_recorder``).
    cores : int
        The cores this process may run on.
    refuse, warn : list of str
        Why the run cannot hold, and what it may lose (empty: neither).
    holds_hz : float
        The highest sample rate (Hz) at which the same CPU projection neither refuses nor
        warns (the round trip was measured at this run's rate only).

    """

    def __init__(self, run, rtt, round_cost, step, cores, verdict_cost=0.0):  # noqa: D107
        self.run, self.rtt, self.round_cost, self.step, self.cores = (
            run, rtt, round_cost, step, cores)
        self.verdict_cost = verdict_cost
        self.period = run.loop.period / run.time_scale
        self.tau = self.period * run.loop.tau_over_t
        self.shares = self.shares_at(self.period)
        self.refuse, self.warn = self._cpu(self.shares)
        if rtt['lost']:
            self.refuse.insert(0, f'{rtt["lost"]} of {rtt["sent"]} probe messages at one per '
                                  'T never came back: the middleware alone cannot carry the rate')
        elif rtt['p99'] > self.tau:
            self.refuse.insert(0, f'the DDS round trip alone, p99 {rtt["p99"] * 1e3:.3g} ms, '
                                  f'is beyond tau {self.tau * 1e3:.3g} ms')
        if self.refuse:
            self.warn = []
        self.holds_hz = self._highest_rate()
        #: the rate a second probe measured the round at, for :attr:`holds_hz` (None: this one)
        self.holds_probed_at = None

    def shares_at(self, period):
        """Return each process's projected share of a core at ``period`` wall s per sample."""
        per_sample = {k: v * self.round_cost for k, v in rounds_per_sample(self.run).items()}
        per_sample['analog_plant'] += self.run.fine_steps * self.step
        if self.run.guard:
            per_sample['stability_guard'] += self.verdict_cost / self.run.guard_every
        return {k: v / period for k, v in per_sample.items()}

    def _cpu(self, shares):
        refuse, warn = [], []
        low, high = SPREAD
        rt = {k: v for k, v in shares.items() if k != 'hybrid_recorder'}
        worst = max(rt, key=rt.get)
        spread = f'runs used {low:g}-{high:g} times their projection'
        if rt[worst] * low > REALTIME_SHARE:
            refuse.append(f'{worst} would need {rt[worst]:.2f} of a core (at most '
                          f'{REALTIME_SHARE:g}; {spread})')
        if sum(rt.values()) * low > REALTIME_SHARE * self.cores:
            refuse.append(f'the real-time processes would need {sum(rt.values()):.2f} of '
                          f'{self.cores} cores')
        if refuse:
            return refuse, warn
        if rt[worst] * high > REALTIME_SHARE:
            warn.append(f'{worst} may need up to {rt[worst] * high:.2f} of a core ({spread}): '
                        'it may fall behind its period')
        total, others = sum(shares.values()) * high, self.rtt.get('others') or 0.0
        if total + others > RECORD_SHARE * self.cores:
            load = f' beside {others:.2f} busy with other work' if others >= 0.05 else ''
            warn.append(f'the run may take up to {total:.2f} of {self.cores} cores{load}: '
                        'the loop may sample stale states and miss frames, and the recorder '
                        '(not real-time) fall behind and lose messages')
        return refuse, warn

    def _highest_rate(self):
        """Bisect the sample rate at which the CPU projection starts to warn or refuse."""
        def fits(hz):
            return self._cpu(self.shares_at(1.0 / hz)) == ([], [])
        lo, hi = 1.0, 1.0e6
        if not fits(lo):
            return 0.0
        if fits(hi):
            return hi
        while hi / lo > 1.0 + 1e-6:
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if fits(mid) else (lo, mid)
        return lo

    @property
    def verdict(self):
        """Return ``'refused'``, ``'warned'`` or ``'holds'``."""
        return 'refused' if self.refuse else 'warned' if self.warn else 'holds'

    def line(self):
        """Return the estimate in one line: the figures, the verdict and the rate it holds."""
        run = self.run
        why = '; '.join(self.refuse or self.warn)
        steps = f'{run.fine_steps} fine step{"s" if run.fine_steps != 1 else ""}'
        guard = (f', guard {run.guard} every {run.guard_every} sample(s)' if run.guard else '')
        head = (f'capacity at T = {self.period * 1e3:.4g} ms wall ({1 / self.period:.5g} Hz, '
                f'tau {run.loop.tau_over_t:g} T, {steps}, {run.release} release{guard}), '
                f'measured here: DDS round trip p50 {_ms(self.rtt["p50"])} / p99 '
                f'{_ms(self.rtt["p99"])} ms')
        if self.rtt['lost']:
            # a probe that lost messages measured no cost per message worth projecting
            return f'{head}: {self.verdict}: {why}'
        sh = ', '.join(f'{k.split("_")[-1]} {v:.2f}' for k, v in self.shares.items())
        head += f', projected CPU {sh} of a core'
        others = (self.rtt.get('others') or 0.0) >= 0.05
        if self.holds_hz < 1.0:
            tail = 'no rate holds beside the other work measured now'
        else:
            where = ', beside the other work measured now,' if others else ' alone'
            tail = f'the CPU projection{where} holds up to {self.holds_hz:.4g} Hz'
            if self.holds_probed_at:
                tail += f' (from a round cost probed at {self.holds_probed_at:.4g} Hz)'
            if self.holds_hz < 1.0 / PROBE_BELOW:
                tail += (f'; a run slower than {PROBE_BELOW * 1e3:g} ms per sample starts '
                         'unprobed')
        return f'{head}: {self.verdict}' + (f': {why}' if why else '') + f'; {tail}'

    def as_dict(self):
        """Return the estimate as plain data (for a run's summary)."""
        return _finite({
                'period': self.period, 'tau': self.tau, 'rtt': self.rtt, 'shares': self.shares,
                'cores': self.cores, 'verdict': self.verdict, 'refuse': self.refuse,
                'warn': self.warn, 'holds_hz': self.holds_hz,
                'holds_probed_at': self.holds_probed_at,
                'round_s': self.round_cost,
                'step_s': self.step, 'verdict_s': self.verdict_cost})


def _ms(v):
    return '-' if v is None or not math.isfinite(v) else f'{v * 1e3:.3g}'


def _finite(v):
    """Return ``v`` with every float that is not finite as None (strict JSON)."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def rounds_per_sample(run):
    """
    Return each process's CPU time per sample of a wall run, in probe round trips.

    Measured (see the module's text), the middle of what was measured: the plant 0.8 + 0.1
    per fine step (+ 0.35 with the ``computer`` release, whose outputs arrive between its
    steps), the computer 0.4 + 0.05 per fine step, the guard as the computer (its verdicts are
    timed apart), the recorder 0.75; runs came up to :data:`SPREAD` above it.  Their
    arithmetic, the plant's steps and the guard's verdicts, is timed on the run's own loop and
    added by :class:`Capacity`.
    """
    fs = run.fine_steps
    rounds = {'analog_plant': 0.8 + 0.1 * fs + (0.35 if run.release == 'computer' else 0.0),
              'digital_computer': 0.4 + 0.05 * fs}
    if run.guard:
        rounds['stability_guard'] = 0.4 + 0.05 * fs
    rounds['hybrid_recorder'] = 0.75
    return rounds


def step_cost(run, n=400):
    """Return the run's own plant's CPU seconds per fine step at wall-like varying lengths."""
    plant = AnalogPlant(run.loop)
    h = run.loop.period / run.fine_steps
    t0 = time.process_time()
    for k in range(n):
        plant.advance_to(plant.t + h * (1.0 + 1e-3 * ((k * 7919) % 13 - 6) / 6))
    return (time.process_time() - t0) / n


def verdict_cost(run, n=40):
    """
    Return the guard's CPU seconds per verdict on the run's own loop (0 for an unguarded run).

    The wall guard's settings, fed by the reference simulation; the mean over the verdicts
    after its windows fill (the first ones find too little to identify and cost less).
    """
    if not run.guard:
        return 0.0
    settings = GuardSettings.for_clock('wall')
    guard = StabilityGuard(run.loop, settings, nominal_timing=True,
                           compensators=run.compensators)
    cost = []

    def judge(j, t, x, m, law, advance):
        c0 = time.process_time()
        guard.add_state(j, t, x, m, law)
        cost.append(time.process_time() - c0)
        return None

    simulate(run.loop, n, overload=run.overload, compensators=run.compensators,
             on_sample=judge)
    tail = cost[len(cost) // 2:] or [0.0]
    return sum(tail) / len(tail)


def estimate(run, rtt, ping_cpu, pong_cpu, step, cores, verdict=0.0):
    """
    Project a wall run's load from the probe's figures (pure: no process, no clock).

    ``rtt`` is the probe's round trip (``p50``, ``p99``, ``max`` s, ``sent``, ``lost``);
    ``ping_cpu`` and ``pong_cpu`` its two processes' CPU seconds per round (a message sent and
    one taken each; their mean is the unit of :func:`rounds_per_sample`); ``step`` the plant's
    CPU seconds per fine step; ``verdict`` the guard's per verdict.  Returns a
    :class:`Capacity`.
    """
    return Capacity(run, rtt, (ping_cpu + pong_cpu) / 2.0, step, cores, verdict)


def probe(period, seconds=PROBE_SECONDS, timeout=60.0):
    """
    Measure the DDS round trip at one message per ``period`` between two real-time processes.

    Returns ``(rtt, ping_cpu, pong_cpu)``: the round trip (``p50``, ``p99``, ``max`` s,
    ``sent``, ``lost``, and ``others``: the cores the machine's other processes kept busy
    meanwhile, None where the kernel does not say) and each process's CPU seconds per round
    while the messages flowed.
    """
    cmd = [sys.executable, '-m', 'hybrid_tools.capacity']
    try:
        return _probe(cmd, period, seconds, timeout)
    except (OSError, subprocess.SubprocessError) as e:
        raise ProbeError(f'the capacity probe could not run: {e}') from None


def _probe(cmd, period, seconds, timeout):
    with DomainLock() as lock, tempfile.TemporaryDirectory() as tmp:
        env = ros_env(lock.domain)
        env[PROFILE_ENV] = write_profile(tmp)
        env[tp.PARENT_ENV] = str(os.getpid())          # they die with this process
        args = [repr(period), repr(seconds)]
        procs, outs, errs = {}, {}, {}
        try:
            for role in ('pong', 'ping'):
                outs[role] = open(os.path.join(tmp, f'{role}.out'), 'w+')
                errs[role] = open(os.path.join(tmp, f'{role}.err'), 'w+')
                procs[role] = Child(cmd + [role] + args, env=env, stdout=outs[role],
                                    stderr=errs[role], stdin=subprocess.DEVNULL)
            _wait_both(procs, errs, timeout)
            got, back = (_last_json(outs[r], errs[r], procs[r], r) for r in ('ping', 'pong'))
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
            for f in list(outs.values()) + list(errs.values()):
                f.close()
    rounds = max(1, got['rounds'])
    rtt = dict(got['rtt'])
    # the other processes' load over the probe: the machine's busy time less the probe's own
    window, busy = max(got.get('window_s', 0.0), 1e-3), got.get('busy_s')
    rtt['others'] = (None if busy is None
                     else max(0.0, busy - got['cpu_s'] - back['cpu_s']) / window)
    return rtt, got['cpu_s'] / rounds, back['cpu_s'] / max(1, back['taken'])


def _how(code):
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'was killed by signal {-code}'
    return f'exited with status {code}'


def _last_line(f):
    f.seek(0)
    lines = [ln.strip() for ln in f.read().splitlines() if ln.strip()]
    return lines[-1][-200:] if lines else ''


def _wait_both(procs, errs, timeout, stopped_for=1.0):
    """
    Wait for the probe's two processes; the first to fail ends the other (ProbeError).

    One stopped (SIGSTOP, a debugger) for ``stopped_for`` seconds fails too: the other would
    wait for it to the end of ``timeout`` (60 s, seen).
    """
    end = time.monotonic() + timeout
    since = {}
    while True:
        codes = {r: p.poll() for r, p in procs.items()}
        for role, code in codes.items():
            if code not in (None, 0):
                said = _last_line(errs[role])
                raise ProbeError(f"the capacity probe's {role} process {_how(code)}"
                                 + (f': {said}' if said else ''))
            if code is None and process_state(procs[role].pid) == 'T':
                since.setdefault(role, time.monotonic())
                if time.monotonic() - since[role] > stopped_for:
                    raise ProbeError(f"the capacity probe's {role} process was stopped "
                                     f'(SIGSTOP or a debugger) for {stopped_for:g} s')
            else:
                since.pop(role, None)
        if all(c == 0 for c in codes.values()):
            return
        if time.monotonic() > end:
            raise ProbeError(f'the capacity probe did not finish in {timeout:g} s')
        time.sleep(0.02)


def _last_json(out, err, proc, role):
    out.seek(0)
    try:
        return json.loads(out.read().strip().splitlines()[-1])
    except (IndexError, ValueError):
        said = _last_line(err) or 'no output'
        raise ProbeError(f"the capacity probe's {role} process gave no figures "
                         f'({_how(proc.returncode)}): {said}') from None


def _messages(period, seconds):
    """Return how many messages the probe sends: one per period, at most MAX_PROBE_MESSAGES."""
    return max(1, min(MAX_PROBE_MESSAGES, int(seconds / period)))


def cached_probe(on_probe=None):
    """
    Return a :func:`probe` of each wall period once, for several runs (a sweep's points).

    ``on_probe`` is called before each probe that is made (a status line).
    """
    got = {}

    def measure(period):
        if period not in got:
            if on_probe is not None:
                on_probe()
            got[period] = probe(period)
        return got[period]
    return measure


def probed(run, mode='check'):
    """Tell whether :func:`check_capacity` measures ``run`` under ``mode`` (refuse a bad one)."""
    if mode not in MODES:
        raise CapacityError(f'--capacity must be one of {", ".join(MODES)}, got {mode!r}')
    return (mode != 'off' and run.clock == 'wall' and run.hosts != 'netns'
            and run.loop.period / run.time_scale < PROBE_BELOW)


def check_capacity(run, mode='check', measure=None):
    """
    Measure and judge a wall run's capacity before it starts; return a :class:`Capacity`.

    Returns None where nothing is measured (a lockstep run, ``mode`` ``'off'``, a run slower
    than :data:`PROBE_BELOW`, hosts in network namespaces).  Raises :class:`CapacityError`
    when the estimate refuses and ``mode`` is ``'check'``.  ``measure`` stands in for
    :func:`probe` (a function of the wall period).
    """
    if not probed(run, mode):
        return None
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):           # its processes end too
            old[sig] = signal.signal(sig, _term_as_interrupt)
    try:
        return _check(run, mode, measure or probe)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _term_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def _check(run, mode, measure):
    period = run.loop.period / run.time_scale
    rtt, ping_cpu, pong_cpu = measure(period)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    step, verdict = step_cost(run), verdict_cost(run)
    cap = estimate(run, rtt, ping_cpu, pong_cpu, step, cores or 1, verdict)
    if cap.verdict != 'holds' and not rtt['lost'] and 1.0 <= cap.holds_hz < 1.0 / period:
        # a round costs more at a lower rate (fewer messages share a wake-up): the rate that
        # holds is projected again from a probe at that rate, so the figure is its own
        # at a rate of two significant figures: runs of one campaign share the probe
        at = float(f'{cap.holds_hz:.2g}')
        again = estimate(run, *measure(1.0 / at), step, cores or 1, verdict)
        cap.holds_hz, cap.holds_probed_at = min(cap.holds_hz, again.holds_hz), at
    if cap.refuse and mode == 'check':
        raise CapacityError(cap.line() + ' (--capacity warn runs it anyway)')
    return cap


# ---- the probe's two processes -------------------------------------------------------------

#: where the kernel keeps every task's CPU time exactly, exited ones included (cgroup v1, v2)
_CPU_USAGE = (('/sys/fs/cgroup/cpuacct/cpuacct.usage', 1e-9),
              ('/sys/fs/cgroup/cpu.stat', 1e-6))


def _busy_s():
    """
    Return the CPU seconds every task on this machine has run so far (None: not known).

    The root cgroup's usage counts run time exactly.  ``/proc/stat`` is not used: its ticks are
    sampled, and a loop waking on a period locked to the tick is charged whole ticks or none
    (measured here: 1.2 cores of load that was not there, one probe in three).
    """
    for path, unit in _CPU_USAGE:
        try:
            with open(path) as f:
                text = f.read()
        except OSError:
            continue
        try:
            if path.endswith('cpu.stat'):
                return int(dict(line.split() for line in text.splitlines())['usage_usec']) * unit
            return int(text.strip()) * unit
        except (KeyError, ValueError):
            continue
    return None


def _realtime(priority):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError):
        pass


def send_paced(publish, msgs, period, sent, start_in):
    """
    Publish ``msgs[k]`` at ``start_in + k * period`` s from now, as a loop's frame thread does.

    From the calling thread, at SCHED_FIFO 20 where allowed, sleeping to absolute deadlines;
    ``sent[k]`` is the instant (monotonic) message k went.  The probe's sender, and the
    paced ping of ``scripts/pingpong.py``.
    """
    _realtime(20)
    t0 = time.monotonic() + start_in
    for k, m in enumerate(msgs):
        left = t0 + k * period - time.monotonic()
        if left > 0:
            time.sleep(left)
        sent[k] = time.monotonic()
        publish(m)


def _main(role, period, seconds):
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from hybrid_common.ros import die_with_parent, LOOP_QOS, make_process_realtime, pack
    from hybrid_common.topics import STATE_FIELDS
    die_with_parent()
    rclpy.init()
    node = rclpy.create_node(f'capacity_{role}')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    make_process_realtime()
    n = _messages(period, seconds)
    end = time.monotonic() + seconds + 30.0
    if role == 'pong':
        pub = node.create_publisher(JointState, PONG, LOOP_QOS)
        seen = {'n': 0, 'cpu0': 0.0, 'last': 0.0}

        def answer(m):
            pub.publish(m)
            seen['n'] += 1
            seen['last'] = time.monotonic()
            if seen['n'] == 1:
                seen['cpu0'] = time.process_time()
        node.create_subscription(JointState, PING, answer, LOOP_QOS)
        while seen['n'] < n and time.monotonic() < end:
            if seen['n'] and time.monotonic() - seen['last'] > PROBE_QUIET:
                break                        # the rest were lost: the ping counts them
            ex.spin_once(timeout_sec=0.05)
        cpu = time.process_time() - seen['cpu0']
        t = time.monotonic() + 1.0          # the last answers reach the ping
        while time.monotonic() < t:
            ex.spin_once(timeout_sec=0.05)
        print(json.dumps({'taken': max(0, seen['n'] - 1), 'cpu_s': cpu}), flush=True)
        return 0
    pub = node.create_publisher(JointState, PING, LOOP_QOS)
    back = {}
    node.create_subscription(JointState, PONG,
                             lambda m: back.setdefault(int(m.position[0]), time.monotonic()),
                             LOOP_QOS)
    while (pub.get_subscription_count() < 1 or not node.count_publishers(PONG)) \
            and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    t = time.monotonic() + 0.5               # discovery settles both ways
    while time.monotonic() < t:
        ex.spin_once(timeout_sec=0.05)
    width = len(STATE_FIELDS)
    msgs = [pack(STATE_FIELDS, [float(k)] + [0.0] * (width - 1), 0.0) for k in range(n)]
    sent = [0.0] * n

    cpu0, busy0, t0 = time.process_time(), _busy_s(), time.monotonic()
    th = threading.Thread(target=send_paced, args=(pub.publish, msgs, period, sent, 0.05),
                          daemon=True)
    th.start()
    stop = time.monotonic() + seconds + 1.0
    while (th.is_alive() or len(back) < n) and time.monotonic() < stop:
        ex.spin_once(timeout_sec=0.05)
    cpu = time.process_time() - cpu0
    busy1, window = _busy_s(), time.monotonic() - t0
    busy = None if busy0 is None or busy1 is None else busy1 - busy0
    rtt = np.array([back[k] - sent[k] for k in range(n) if k in back and sent[k]])
    got = rtt.size > 0                       # None: no message came back to time
    out = {'p50': float(np.percentile(rtt, 50)) if got else None,
           'p99': float(np.percentile(rtt, 99)) if got else None,
           'max': float(rtt.max()) if got else None, 'sent': n, 'lost': n - len(back)}
    print(json.dumps({'rtt': out, 'rounds': n, 'cpu_s': cpu, 'busy_s': busy,
                      'window_s': window}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(_main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3])))
