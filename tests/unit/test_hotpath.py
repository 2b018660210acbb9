"""
The wall loop's hot path (issue 33), against rclpy, scipy and the eager computations.

Per-step messages serialized without a message
object, read back by rclpy's own deserializer; the plant's steps of any length against
scipy's expm (1e-10 relative after 200 steps); the computer's lazily worked-out estimate
equal to the estimator's at every sample; the CPU meter of the final reports.
"""

import math

from compensators import LoopConfig, RunConfig
from compensators.adapt import DelayEstimator
from compensators.sim import AnalogPlant, DigitalComputer
from hybrid_common import topics as tp
from hybrid_common.ros import CpuMeter, pack, RawPacker, unpack, unpack_raw
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState


@pytest.mark.parametrize('fields', [tp.state_fields(('Q', 'alpha')), tp.APPLIED_FIELDS,
                                    tp.output_fields(('x1', 'x2', 'x3'))])
def test_raw_messages_are_rclpy_messages(fields):
    values = [math.pi * (k + 1) * (-1) ** k for k in range(len(fields))]
    packer = RawPacker(fields)
    raw = packer.pack(values, 12.345678901)
    ref = serialize_message(pack(fields, values, 12.345678901))
    # the same bytes but padding (which rclpy leaves as it finds it)
    assert len(raw) == packer.encoder.size <= len(ref)
    for at, part in packer.encoder.fixed():
        assert raw[at:at + len(part)] == ref[at:at + len(part)] == part
    msg = deserialize_message(raw, JointState)
    assert unpack(msg) == dict(zip(fields, values)) == unpack_raw(raw)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == tp.to_stamp(12.345678901)


def test_raw_damaged_bytes_are_refused():
    raw = RawPacker(tp.APPLIED_FIELDS).pack([1.0, 2.0, 3.0, 4.0], 0.0)
    with pytest.raises(ValueError):
        unpack_raw(raw[:20])


def _cfg(period=1 / 1024):
    ma = -(2 * math.pi / (20 * period)) ** 2
    return LoopConfig(mq=-math.sqrt(-ma), ma=ma, period=period, tau_over_t=1.0,
                      compensator='delay')


def test_plant_steps_of_any_length_equal_the_cached_steps():
    # the same instants reached by steps the cache knows and by steps it never saw
    cfg = _cfg()
    a = AnalogPlant(cfg)
    rng = np.random.default_rng(3)
    t = 0.0
    for k in range(200):
        t_next = t + cfg.period / 2 * (1 + 1e-3 * rng.uniform())
        a.advance_to(t_next)
        if k % 4 == 0:
            a.release(0.1 * k)
        t = t_next
    c = AnalogPlant(cfg)               # its maps from scipy's expm, step by step
    import scipy.linalg
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2], aug[2, 3] = c.a, c.b, 1.0
    x, rng, t = np.array(cfg.x0, float), np.random.default_rng(3), 0.0
    u = 0.0
    for k in range(200):
        t_next = t + cfg.period / 2 * (1 + 1e-3 * rng.uniform())
        e = scipy.linalg.expm(aug * (t_next - t))
        x = e[:2, :2] @ x + e[:2, 2] * u
        if k % 4 == 0:
            u = 0.1 * k
        t = t_next
    scale = max(1.0, float(np.max(np.abs(x))))
    assert np.max(np.abs(a.x - x)) <= 1e-10 * scale


def test_lazy_estimate_equals_the_estimator_at_each_sample():
    cfg = _cfg(0.01)
    run = RunConfig(loop=cfg)
    comp = DigitalComputer(cfg, run.compensators, run.adaptation)
    est = DelayEstimator(run.adaptation.window)
    assert comp.estimate is None
    for j in range(40):
        t = j * cfg.period
        comp.compute((0.1, 0.2), 0.0, t, j)
        est.sampled(t)
        e = est.estimate(t)
        assert comp.estimate == e
        comp.released(t, t + cfg.period * 1.3)
        est.released(t, t + cfg.period * 1.3)


def test_cpu_meter():
    m = CpuMeter()
    assert m.report() == {}
    m.start()
    end = sum(range(200000))
    r = m.report()
    assert end and r['cpu_s'] >= 0 and r['run_wall_s'] > 0 and r['cpu_share'] >= 0
