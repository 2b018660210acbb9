"""
Per-step profile of the wall loop's two halves, in one process (not a test).

What one fine step of the plant and one sample of the computer cost on this machine, part by
part, at T = 1/1024 s (20 samples per cycle, tau = T, fine steps 2): the exact step for a step
length seen before (a cache hit: lockstep) and for a new one (every wall step), the state read
and the overload check, serializing a state (the CDR bytes of
:class:`hybrid_common.ros.RawPacker` against a JointState object from ``pack``), publishing it
to a reader in a second process, taking and decoding it (a reader in this one); the computer's
law and bookkeeping per sample; a bare wake-up of a SCHED_FIFO thread. Each figure is the
median of ``--repeats`` (default 5) timings of ``--n`` (default 4000) calls, in microseconds
(the DDS calls: the median of single calls made once per fine step, as the loop makes them),
and the share of a core it takes at 2048 steps (1024 samples) per second.
"""

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

from bench_scale import sleep_lateness
from compensators import LoopConfig, RunConfig
from compensators.sim import AnalogPlant, DigitalComputer
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile
from hybrid_common.ros import LOOP_QOS, pack, RawPacker, take_all, unpack_raw
from hybrid_tools.processes import DomainLock, ros_env
import numpy as np

PERIOD = 1 / 1024
STEPS_PER_S = 2 / PERIOD

_SINK = r"""
import sys, time, rclpy
from sensor_msgs.msg import JointState
from hybrid_common.ros import LOOP_QOS
rclpy.init()
n = rclpy.create_node('bench_step_sink')
n.create_subscription(JointState, '/bench/step', lambda m: None, LOOP_QOS, raw=True)
print('ready', flush=True)
end = time.monotonic() + float(sys.argv[1])
try:
    while time.monotonic() < end:
        rclpy.spin_once(n, timeout_sec=0.1)
except BaseException:
    pass
"""


def timed(fn, n, repeats):
    """Return the median over ``repeats`` of the mean microseconds of ``n`` calls of ``fn``."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(out))


def paced(fn, n, period, before=None):
    """
    Return the median microseconds of ``fn`` called once per ``period`` (as the loop does).

    ``before`` runs half a period ahead of each call, untimed (a message to take).
    """
    out = []
    t0 = time.monotonic()
    for k in range(1, n + 1):
        if before is not None:
            left = t0 + (k - 0.5) * period - time.monotonic()
            if left > 0:
                time.sleep(left)
            before()
        left = t0 + k * period - time.monotonic()
        if left > 0:
            time.sleep(left)
        a = time.perf_counter()
        fn()
        out.append(time.perf_counter() - a)
    return float(np.median(out)) * 1e6


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--n', type=int, default=4000)
    p.add_argument('--repeats', type=int, default=5)
    args = p.parse_args()
    n, reps = args.n, args.repeats
    ma = -(2 * math.pi / (20 * PERIOD)) ** 2
    cfg = LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=PERIOD, tau_over_t=1.0,
                     compensator='delay')
    run = RunConfig(loop=cfg, clock='wall', fine_steps=2)
    plant = AnalogPlant(cfg)
    h = PERIOD / 2
    rng = np.random.default_rng(1)
    jitter = iter(rng.uniform(0.999, 1.001, size=n * reps + 10).tolist())
    rows = []

    def cached():
        plant.advance_to(plant.t + h)

    def any_length():
        plant.advance_to(plant.t + h * next(jitter))

    limits = cfg.model.state_limits(run.overload)
    rows.append(('plant', 'exact step, a length seen before (lockstep)', timed(cached, n, reps)))
    rows.append(('plant', 'exact step, a new length (every wall step)',
                 timed(any_length, n, reps)))
    rows.append(('plant', 'state read, input, moment, overload check', timed(
        lambda: cfg.model.beyond(plant.measured() + (plant.input_at(), plant.applied_moment()),
                                 limits + (math.inf, math.inf)), n, reps)))
    layout = tp.state_fields(cfg.model.states)
    row = tuple(float(k) for k in range(len(layout)))
    raw = RawPacker(layout)
    rows.append(('plant', 'serialize a state: CDR bytes (RawPacker)',
                 timed(lambda: raw.pack(row, 1.25), n, reps)))
    rows.append(('plant', 'serialize a state: JointState object (pack)',
                 timed(lambda: pack(layout, row, 1.25), n, reps)))
    import rclpy
    from sensor_msgs.msg import JointState
    with DomainLock() as lock, tempfile.TemporaryDirectory() as tmp:
        env = ros_env(lock.domain)
        env[PROFILE_ENV] = write_profile(tmp)
        os.environ.update({k: v for k, v in env.items() if k.startswith(('ROS_', 'FASTRTPS'))})
        sink = subprocess.Popen([sys.executable, '-c', _SINK, '60'], env=env,
                                stdout=subprocess.PIPE, text=True)
        try:
            sink.stdout.readline()
            rclpy.init()
            node = rclpy.create_node('bench_step')
            pub = node.create_publisher(JointState, '/bench/step', LOOP_QOS)
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            data = raw.pack(row, 1.25)
            msg = pack(layout, row, 1.25)
            rows.append(('plant', 'publish the bytes (to a reader in another process)',
                         paced(lambda: pub.publish(data), n, h)))
            rows.append(('plant', 'publish a JointState object (the same readers)',
                         paced(lambda: pub.publish(msg), n, h)))
            # the computer's side: a reader in this process (the sink reads on)
            sub = node.create_subscription(JointState, '/bench/step', lambda m: None, LOOP_QOS,
                                           raw=True)
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.5)
            take_all(sub)

            def take():
                got = take_all(sub)
                return unpack_raw(got[-1][0]) if got else None
            rows.append(('computer', 'take the newest state and decode it',
                         paced(take, n, h, before=lambda: pub.publish(data))))
            node.destroy_node()
            rclpy.try_shutdown()
        finally:
            sink.terminate()
            sink.wait(timeout=10)
    comp = DigitalComputer(cfg, run.compensators, run.adaptation)
    count = iter(range(n * reps + 10))

    def sample():
        j = next(count)
        comp.compute((0.1, 0.2), 0.0, j * PERIOD, j)
        comp.released(j * PERIOD, (j + 1) * PERIOD)
    rows.append(('computer', 'the law and its bookkeeping per sample', timed(sample, n, reps)))
    out = RawPacker(tp.output_fields(cfg.model.states))
    orow = tuple(float(k) for k in range(len(tp.output_fields(cfg.model.states))))
    rows.append(('computer', 'serialize an output (CDR bytes)',
                 timed(lambda: out.pack(orow, 1.0), n, reps)))
    late, rt = sleep_lateness(2.0, h)
    wake = float(np.median(late)) * 1e6
    rows.append(('both', f"a wake-up's lateness, median (SCHED_FIFO: {rt})", wake))
    print(f'per-step profile at T = 1/1024 s, fine steps 2 (us per call; core share at '
          f'{STEPS_PER_S:.0f} plant steps or {1 / PERIOD:.0f} computer samples per s)')
    print(f'{"who":9} {"what":62} {"us":>7} {"share":>6}')
    for who, what, us in rows:
        rate = 1 / PERIOD if who == 'computer' else STEPS_PER_S
        print(f'{who:9} {what:62} {us:7.1f} {us * 1e-6 * rate:6.3f}')


if __name__ == '__main__':
    main()
