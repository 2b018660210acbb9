"""
Runs through the test rig's parts (``--rig``) with real nodes: the reference, and the interlock.

A lockstep run of the RTHS benchmark with its rig (sensor noise, 18-bit converters, the
+-3.8 V saturation) and ATS must equal the reference simulation, which composes the same rig
(1e-9 relative), while differing visibly from the run without it; every command it sent lies
on the converter's grid and within the saturation; ``hybrid analyze`` recomputes every output
with the rig (no mismatch) and says what the exact model leaves out.  A force limit stops a run
as an overload at the sample the reference simulation stops at.
"""

import json

from lockstep import assert_equals_reference
import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures('nodes')

_T = '0.0009765625'


def test_a_lockstep_run_through_the_benchmark_rig_equals_the_reference(tmp_path, cli):
    from compensators.sim import simulate
    from hybrid_tools.recording import read_recording
    out = tmp_path / 'rig.mcap'
    p = cli('run', '--plant', 'rths-benchmark', '-T', _T, '-c', 'ats', '--excite',
            'chirp:f0=0.5,f1=8,duration=1.5,amp=1', '--rig', 'benchmark,seed=4',
            '--problem-time', '1.5', '--fine-steps', '2', '--out', str(out), timeout=240)
    assert p.returncode == 0, p.stderr
    rec = read_recording(str(out))
    loop = rec.config.loop
    assert loop.rig is not None and loop.rig.seed == 4 and loop.rig.bits == 18
    o = rec.output
    ref = assert_equals_reference(o, loop)
    bare = simulate(loop.replace(rig=None), o['j'].size)
    assert np.max(np.abs(bare.y - ref.y)) > 0.1 * np.max(np.abs(ref.y))   # it saturated
    volts = o['y'] * 1000.0                                   # 1 V per mm
    q = 2.0 ** -18
    assert np.max(np.abs(volts)) <= 3.8 + 1e-12 and np.any(np.abs(volts) >= 3.8 - q)
    assert np.max(np.abs(volts / q - np.round(volts / q))) < 1e-6
    a = cli('analyze', str(out), '--json', timeout=120)
    assert a.returncode == 0, a.stderr
    res = json.loads(a.stdout)
    assert res['mismatch'] == [] and res['rig']['parts']['seed'] == 4
    assert 'criteria' in res and res['criteria']['J2'] > 0
    text = cli('analyze', str(out), timeout=120)
    assert text.returncode == 0 and 'rig: noise=' in text.stdout


def test_the_rig_s_force_limit_stops_the_run_where_the_reference_stops(tmp_path, cli):
    from compensators.sim import simulate
    from hybrid_tools.analysis import final_reports
    from hybrid_tools.recording import read_recording
    out = tmp_path / 'limit.mcap'
    p = cli('run', '--plant', 'rths-benchmark', '-T', _T, '-c', 'linear', '--excite',
            'sine:f=2,amp=2', '--rig', 'force_limit=0.05', '--problem-time', '1.0',
            '--fine-steps', '2', '--out', str(out), timeout=240)
    assert p.returncode == 0, p.stderr                    # the run's answer, as an overload
    assert 'FORCE LIMIT at problem time' in p.stdout and "the rig's limit 0.05" in p.stdout
    rec = read_recording(str(out))
    plant, _ = final_reports(rec)
    assert plant['state'] == 'overload' and plant['reason'] == 'force_limit'
    assert abs(plant['force']) > 0.05
    loop = rec.config.loop
    ref = simulate(loop, 1024, overload=rec.config.overload)
    assert ref.overload_at is not None
    # the plant checks every fine step, the reference every sample: it stops within a period
    assert ref.overload_at - loop.period <= plant['t'] <= ref.overload_at + 1e-12
