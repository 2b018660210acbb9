"""
The test rig's parts (``--rig``, :mod:`compensators.rig`): noise, converters, limits.

Independent checks: the noise's sample RMS against the stated RMS (4096 draws per output: a
relative standard error of 1.1 %, tolerance 5 %), its draws per sample independent of the
order they are asked in; the converters' values on the 2**-bits volt grid and within half an
interval of the input; the saturation's clip; the benchmark's numbers from its reference
code's noise powers; bad specifications one line (exit 2 on the command line); a run without
a rig keeps its digest (older recordings stay valid).
"""

import math

from compensators import ConfigError, LoopConfig
from compensators.rig import BENCHMARK, parse_rig
from compensators.runconfig import RunConfig
from compensators.sim import simulate
import numpy as np
import pytest


def _bench(rig):
    return LoopConfig.make(plant='rths-benchmark', compensator='linear', rig=rig)


def test_the_benchmark_rig_is_its_reference_code_s():
    # band-limited white noise of power P at sample time 1/4096 s has variance P * 4096
    assert BENCHMARK['noise'][0] == pytest.approx(1.6e-5, rel=1e-12)
    assert BENCHMARK['noise'][1] == pytest.approx(math.sqrt(1.16e-3 * 4096) / 1000, rel=1e-12)
    r = _bench('benchmark').rig
    assert (r.bits, r.saturation, r.force_limit, r.seed) == (18, 3.8, None, 0)
    assert _bench('benchmark,seed=9,force_limit=2.5').rig.force_limit == 2.5


def test_noise_has_its_rms_and_does_not_depend_on_the_order_of_samples():
    r = _bench('noise=1e-3:2e-2,seed=5').rig
    clean = (0.01, 1.5)
    draws = np.array([r.measure(j, clean) for j in range(4096)]) - clean
    np.testing.assert_allclose(draws.std(axis=0), [1e-3, 2e-2], rtol=0.05)
    assert abs(np.corrcoef(draws.T)[0, 1]) < 0.06           # the outputs' noise independent
    backwards = [r.measure(j, clean) for j in reversed(range(20))][::-1]
    assert backwards == [r.measure(j, clean) for j in range(20)]
    assert r.measure(3, clean) != _bench('noise=1e-3:2e-2,seed=6').rig.measure(3, clean)


def test_converters_quantise_to_the_volt_grid_and_saturate_the_command():
    r = _bench('bits=10,saturation=2').rig             # 1 V per mm on the displacements
    q = 2.0 ** -10
    rng = np.random.default_rng(1)
    for u in rng.uniform(-1.9e-3, 1.9e-3, 200):
        c = r.command(u)
        assert abs(c * 1000 / q - round(c * 1000 / q)) < 1e-9
        assert abs(c - u) <= 0.5 * q / 1000 + 1e-15
        xm, fm = r.measure(0, (u, 0.123456789))
        assert abs(xm - u) <= 0.5 * q / 1000 + 1e-15
        assert fm == 0.123456789                         # the force channel has no volt scale
    assert r.command(5e-3) == 2e-3 and r.command(-1.0) == -2e-3


def test_a_rig_on_another_plant_converts_at_one_volt_per_unit():
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, rig='bits=4,saturation=0.5')
    assert cfg.rig.command(0.3) == 0.3125 and cfg.rig.command(0.9) == 0.5
    tr = simulate(cfg, 40)
    assert np.all(np.abs(tr.y) <= 0.5) and np.all(np.abs(tr.y * 16 - np.round(tr.y * 16)) == 0)


def test_the_rig_round_trips_and_leaves_rigless_digests_alone():
    cfg = _bench('benchmark,seed=4,force_limit=3')
    back = LoopConfig.from_dict(cfg.to_dict())
    assert back.rig == cfg.rig and back == cfg
    plain = _bench(None)
    assert 'rig' not in plain.to_dict()
    assert RunConfig(loop=plain).digest() != RunConfig(loop=cfg).digest()


@pytest.mark.parametrize('spec,needle', [
    ('benchmark,foo=1', "no part 'foo'"),
    ('noise=1', 'one RMS per measured output'),
    ('bits=0', 'bits must be in'),
    ('bits=8.5', 'whole number'),
    ('saturation=nan', 'must be finite'),
    ('noise=1:x', 'must be a number'),
    ('noise', 'key=value'),
    ('seed=1,seed=2', 'twice'),
])
def test_bad_rigs_are_one_line(spec, needle):
    with pytest.raises(ConfigError, match=needle):
        _bench(spec)


def test_the_benchmark_rig_is_the_benchmark_plant_s_and_force_needs_a_force():
    with pytest.raises(ConfigError, match='not rths-benchmark'):
        LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, rig='benchmark')
    with pytest.raises(ConfigError, match='names no force output'):
        LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, rig='force_limit=1')
    with pytest.raises(ValueError, match='input compensation'):
        simulate(LoopConfig.make(plant='rths-benchmark', compensator='input', rig='bits=8'), 3)
    assert parse_rig('', 'pitch', ('Q', 'alpha')) is None


def test_a_bad_rig_on_the_command_line_is_one_line_and_exit_2(hybrid_main):
    p = hybrid_main('roots', '--plant', 'rths-benchmark', '-T', '0.001', '--rig', 'bits=99')
    assert p.returncode == 2, p
    assert len(p.stderr.strip().splitlines()) == 1 and 'bits must be in' in p.stderr


def test_the_reference_simulation_stops_at_the_force_limit():
    cfg = LoopConfig.make(plant='rths-benchmark', compensator='linear',
                          excitation='sine:f=2,amp=2', rig='force_limit=0.05')
    tr = simulate(cfg, 2048, overload=1e4)
    assert tr.overload_at is not None
    fm = tr.x[:, 2]                                     # the force state fa is fm (C row 2)
    assert np.all(np.abs(fm) <= 0.05) and tr.t.size < 2048
