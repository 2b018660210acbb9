"""
Integration tests: the real node processes over DDS (each run on its own ROS domain).

Reference values come from the library's reference simulation (compensators.sim.simulate),
which the lockstep run must reproduce to rounding: 1e-9 relative to the trajectory's
largest value.
"""

import os
import signal
import subprocess
import sys
import time

from cases import LOCKSTEP
from compensators import LoopConfig, RunConfig
from compensators.sim import simulate
from hybrid_common import topics as tp
from hybrid_tools.errors import RunFailed
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
from progress import when_recorded
import pytest

pytestmark = pytest.mark.usefixtures('nodes')


def make_run(comp, mq=-1.0, n=10.0, tau=None, cycles=2.0, clock='lockstep', fine=10, **kw):
    loop = LoopConfig.make(mq, -1.0, samples_per_cycle=n, compensator=comp, tau_over_t=tau)
    return RunConfig(loop=loop, clock=clock, cycles=cycles, fine_steps=fine, **kw)


def check_matches_reference(rec, loop):
    out = rec.output
    nj = out['j'].size
    assert nj > 5
    np.testing.assert_array_equal(out['j'], np.arange(nj))          # none lost, none reordered
    ref = simulate(loop, nj)
    for ours, theirs in ((out['Q'], ref.q), (out['alpha'], ref.alpha), (out['m'], ref.m),
                         (out['y'], ref.y)):
        scale = max(np.max(np.abs(theirs)), 1e-300)
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * scale


CASES = LOCKSTEP


@pytest.mark.parametrize('comp,tau', CASES)
def test_lockstep_matches_reference(tmp_path, comp, tau):
    run = make_run(comp, n=12.0, tau=tau)
    s = run_loop(run, str(tmp_path / 'r.mcap'))
    assert s['outcome'] in ('done', 'overload')       # some of these loops are unstable at 12
    rec = read_recording(s['file'])
    assert rec.config == run
    check_matches_reference(rec, run.loop)
    # the plant applied every output at its release instant jT + tau
    ap = rec.applied
    np.testing.assert_allclose(ap['t_applied'], (ap['j'] + run.loop.tau_over_t) * run.loop.period,
                               rtol=0, atol=1e-12)


def test_lockstep_is_bit_identical_when_repeated(tmp_path):
    run = make_run('quadratic', n=15.0, tau=0.7)
    recs = [read_recording(run_loop(run, str(tmp_path / f'r{i}.mcap'))['file']) for i in range(2)]
    # both whole (an empty or cut pair would compare equal too)
    for rec in recs:
        assert rec.state['t'].size == run.n_states and not rec.truncated
        assert rec.output['j'].size == run.n_samples and rec.applied['j'].size > 0
    for topic in ('state', 'output', 'applied'):
        a, b = getattr(recs[0], topic), getattr(recs[1], topic)
        for k in a:
            if k == 'log_time':
                continue
            assert np.array_equal(a[k], b[k]), (topic, k)
    assert recs[0].counts == recs[1].counts


def test_overload_stops_cleanly(tmp_path):
    # linear prediction at 10 samples/cycle on M_Q = -1 is unstable (limit 13.9)
    run = make_run('linear', n=10.0, cycles=40, overload=50.0)
    s = run_loop(run, str(tmp_path / 'o.mcap'))
    assert s['outcome'] == 'overload'
    rec = read_recording(s['file'])
    st = rec.state
    assert np.all(np.isfinite(st['Q'])) and np.all(np.isfinite(st['alpha']))
    assert st['overload'][-1] == 1.0 and np.all(st['overload'][:-1] == 0.0)
    assert any(x.get('state') == 'overload' for x in rec.status)
    assert max(abs(st['Q'][-1]), abs(st['alpha'][-1])) > 50.0
    check_matches_reference(rec, run.loop)


@pytest.mark.usefixtures('wall_clock')
def test_wall_run_measures_timing(tmp_path):
    # time scale 1 (T = 0.31 s of wall time): this 2-core machine stalls whole for up to
    # 0.2 s now and then, which at a shorter period is a missed frame (an incomplete run)
    run = make_run('linear', n=20.0, cycles=1.0, clock='wall', fine=20, time_scale=1.0)
    s = run_loop(run, str(tmp_path / 'w.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    diag = [d for d in rec.diagnostics if d['name'] == 'digital_computer'][-1]['values']
    T = run.loop.period
    assert float(diag['period_mean']) == pytest.approx(T, rel=0.05)
    assert float(diag['delay_mean']) == pytest.approx(run.loop.tau, rel=0.25, abs=0.05 * T)
    for k in ('overruns', 'missed', 'stale', 'period_p99', 'delay_p99'):
        assert k in diag
    # outputs take effect about tau after their sample
    out, ap = rec.output, rec.applied
    n = min(out['j'].size, ap['j'].size)
    lag = ap['t_applied'][:n] - out['t_sample'][:n]
    assert np.median(lag) == pytest.approx(run.loop.tau, rel=0.25)


def test_recording_is_a_ros2_mcap(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    run = make_run('linear', n=12.0, cycles=1.0)
    path = run_loop(run, str(tmp_path / 'm.mcap'))['file']
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes       # complete, indexed
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in ch.metadata
            assert 'reliability:' in ch.metadata['offered_qos_profiles']
        for sch in summary.schemas.values():
            assert sch.encoding == 'ros2msg'
            if sch.name == 'sensor_msgs/msg/JointState':
                assert b'MSG: std_msgs/Header' in sch.data
                assert b'MSG: builtin_interfaces/Time' in sch.data
        n = 0
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            n += 1
            if channel.topic == '/plant/state':
                assert list(decoded.name)[:3] == ['t', 'Q', 'alpha']
        assert n == sum(summary.statistics.channel_message_counts.values())
        meta = list(reader.iter_metadata())
        assert meta and meta[0].name == 'hybrid_run'
        assert '"compensator": "linear"' in meta[0].metadata['config']


@pytest.mark.parametrize('name,sig', [
    (tp.RECORDER, signal.SIGINT), (tp.RECORDER, signal.SIGTERM), (tp.RECORDER, signal.SIGKILL),
    (tp.COMPUTER, signal.SIGKILL), (tp.PLANT, signal.SIGKILL), (tp.COMPUTER, signal.SIGTERM)])
@pytest.mark.usefixtures('wall_clock')
def test_kill_a_node(tmp_path, name, sig):
    # a wall-clock run of ~12 s, one process signalled once 40 states are on disk (not at a
    # fixed time: under load the recorder may not have recorded one state 4 s in)
    run = make_run('delay', n=20.0, cycles=2.0, clock='wall', fine=20, time_scale=1.0)
    path = str(tmp_path / 'k.mcap')
    holder = {}
    with pytest.raises(RunFailed) as ei:
        run_loop(run, path, on_start=when_recorded(path, 40, name, [(0.0, sig)], holder))
    assert 'error' not in holder, holder
    assert name in str(ei.value)
    rec = read_recording(path)                     # still readable
    assert rec.counts.get('/plant/state', 0) >= holder['reached']
    if name == 'hybrid_recorder' and sig == signal.SIGKILL:
        assert rec.truncated                        # no summary, recovered what was flushed
        # at most the last second is lost (chunks are flushed every 0.5 s)
        assert rec.state['log_time'].max() >= holder['signalled_at'] - 1.0
    elif name == 'hybrid_recorder':
        assert not rec.truncated
    else:
        assert not rec.truncated                    # the recorder was stopped cleanly


@pytest.mark.usefixtures('wall_clock')
def test_sigint_to_hybrid_run_leaves_complete_file_and_no_orphans(tmp_path):
    path = tmp_path / 'i.mcap'
    p = subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'run', '--mq', '-1', '-N', '20',
                          '-c', 'delay', '--cycles', '5', '--clock', 'wall', '--out', str(path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not path.exists() or path.stat().st_size < 20000):
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=60)
    assert p.returncode != 0
    rec = read_recording(str(path))
    assert not rec.truncated and rec.counts['/plant/state'] > 10
    # nothing of that session is left running
    time.sleep(0.5)
    left = subprocess.run(['pgrep', '-s', str(p.pid)], capture_output=True,
                          text=True).stdout.split()
    assert left == []


def test_bad_node_parameter_exits_before_running(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID='101', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    cases = [('analog_node.analog_plant', a) for a in (
        ['-p', 'mq:=1.0'], ['-p', 'compensator:=bogus'], ['-p', 'period:=-1.0'],
        ['-p', 'fine_steps:=0'], ['-p', 'clock:=sundial'], ['-p', 'mq:=abc'],
        ['-p', 'fine_steps:=2.5'], ['-p', 'wait_for_recorder:=3'], ['-p', 'startup_timeout:=abc'],
        ['-p', 'cycles:=1e5', '-p', 'fine_steps:=1000'])]
    cases += [('hybrid_recorder.hybrid_recorder', ['-p', 'output:=5']),
              ('hybrid_recorder.hybrid_recorder', ['-p', 'flush_period:=fast']),
              ('digital_node.digital_computer', ['-p', 'tau_over_t:=true'])]
    for module, args in cases:
        p = subprocess.run([sys.executable, '-m', module, '--ros-args', *args],
                           capture_output=True, text=True, timeout=60, env=env)
        assert p.returncode == 2, (args, p.stderr)
        assert 'Traceback' not in p.stderr
        assert len([ln for ln in p.stderr.splitlines() if 'error' in ln]) == 1, p.stderr


def test_lockstep_is_independent_of_machine_load(tmp_path):
    # two busy-looping processes compete for both cores; the lockstep run still equals the
    # reference simulation to rounding
    hog = 'import time\nt=time.time()+120\nwhile time.time()<t: pass'
    hogs = [subprocess.Popen([sys.executable, '-c', hog]) for _ in range(2)]
    try:
        run = make_run('quadratic', n=30.0, tau=1.0, cycles=2.0)
        s = run_loop(run, str(tmp_path / 'load.mcap'))
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert s['outcome'] == 'done'
    check_matches_reference(read_recording(s['file']), run.loop)
