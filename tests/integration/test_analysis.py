"""
Replay of recordings into root and error analysis (integration: real processes over DDS).

Analytic reference values: compensators' exact loop model (tested against the paper's
polynomial and an independent simulation in test_loop_model.py).
"""

import json
import os
import subprocess
import sys
import time

from cases import ANALYSED
from compensators import LoopConfig, roots, RunConfig, stability_limit
from compensators.identify import identify_modes
from hybrid_tools.analysis import analyze
from hybrid_tools.campaign import measured_limit, run_sweep
from hybrid_tools.launch import run_loop
from hybrid_tools.recording import read_recording
import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures('nodes')


def lockstep(tmp_path, comp, mq, n, tau=None, cycles=12.0, fine=10, name='r'):
    loop = LoopConfig.make(mq, -1.0, samples_per_cycle=n, compensator=comp, tau_over_t=tau)
    run = RunConfig(loop=loop, clock='lockstep', cycles=cycles, fine_steps=fine)
    path = str(tmp_path / f'{name}.mcap')
    run_loop(run, path)
    return analyze(read_recording(path)), loop


def dominant_analytic(loop):
    r = roots(loop)
    return r.s[np.argmax(np.abs(r.z))]


def test_identify_modes_on_synthetic_signal():
    # two known modes in two channels, no noise: recovered to 1e-10
    z = np.array([0.9 * np.exp(0.3j), 0.9 * np.exp(-0.3j), 0.5])
    j = np.arange(60)
    sig = np.c_[np.real(2 * z[0] ** j + 0.3 * z[2] ** j), np.imag(z[0] ** j) - np.real(z[2] ** j)]
    zi, _ = identify_modes(sig, rel_tol=1e-9)
    assert zi.size == 3
    np.testing.assert_allclose(np.sort_complex(zi), np.sort_complex(z), atol=1e-10)


@pytest.mark.parametrize('comp,mq,n_unstable,n_stable', [('linear', -1.0, 10.0, 20.0),
                                                         ('quadratic', -1.0, 20.0, 40.0)])
def test_low_rate_instability_is_found(tmp_path, comp, mq, n_unstable, n_stable):
    a, loop = lockstep(tmp_path, comp, mq, n_unstable, name='u')
    assert a['stable'] is False
    s_an = dominant_analytic(loop)
    s_id = complex(*a['dominant']['identified'])
    assert s_an.real > 0 and abs(s_an.imag) > 0                   # a growing oscillation
    assert abs(s_id - s_an) <= 0.05 * abs(s_an)
    b, _ = lockstep(tmp_path, comp, mq, n_stable, name='s')
    assert b['stable'] is True and b['overload'] is False


def test_lockstep_sweep_locates_case3_boundary(tmp_path):
    base = RunConfig(loop=LoopConfig.make(-1.0, -1.0, samples_per_cycle=13, compensator='linear'),
                     clock='lockstep', cycles=8.0, fine_steps=10)
    results, _ = run_sweep(base, [11.0, 12.0, 13.0, 14.0, 15.0, 16.0], str(tmp_path),
                           progress=False)
    meas = measured_limit(results)
    ana = stability_limit(base.loop).samples_per_cycle
    assert meas is not None and abs(meas - ana) <= 1.0


ALL = ANALYSED


@pytest.mark.parametrize('comp,tau,n', ALL)
def test_every_compensator_identified_roots_match(tmp_path, comp, tau, n):
    # lockstep data are exact to rounding: each identified root within 1e-6 of an analytic one
    a, loop = lockstep(tmp_path, comp, -1.0, n, tau=tau, cycles=4.0)
    assert a['identified']['order'] >= 2
    for d in a['distance']:
        assert d['distance'] <= 1e-6 * max(1.0, abs(complex(*d['analytic'])))
    # and the two principal roots are among those identified
    an = np.array([complex(*v) for v in a['analytic']['s']])
    pr = an[[r['principal'] for r in a['analytic']['roots']]]
    ident = np.array([complex(*v) for v in a['identified']['s']])
    for p in pr:
        assert np.min(np.abs(ident - p)) <= 1e-6 * max(1.0, abs(p))


@pytest.mark.usefixtures('wall_clock')
def test_wall_run_roots_agree_within_jitter_tolerance(tmp_path):
    # time-scaled wall run of case III, stable side (N = 20). Tolerance from the measured
    # jitter: |ds/dtau| * 3 sigma_tau + |ds/dT| * 3 sigma_T (finite differences of the
    # exact model) plus 2 % for the matrix-pencil fit of a non-ideal (jittered) signal.
    # time scale 1 (T = 0.52 s of wall time) rides out this machine's stalls of up to 0.2 s
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=12.0, compensator='linear')
    run = RunConfig(loop=loop, clock='wall', cycles=3.0, fine_steps=20, time_scale=1.0)
    path = str(tmp_path / 'w.mcap')
    run_loop(run, path)
    a = analyze(read_recording(path))
    tm = a['timing']
    t_r, d_r = tm['period']['mean'], tm['delay']['mean']

    def dom(period, tau):
        c = LoopConfig(mq=-1.0, ma=-1.0, period=period, tau_over_t=tau / period,
                       compensator='linear')
        return dominant_analytic(c)
    s0 = dom(t_r, d_r)
    h = 1e-4
    ds_dtau = abs(dom(t_r, d_r + h) - s0) / h
    ds_dt = abs(dom(t_r + h, d_r) - s0) / h
    tol = ds_dtau * 3 * tm['delay']['std'] + ds_dt * 3 * tm['period']['std'] + 0.02 * abs(s0)
    s_id = complex(*a['dominant']['identified'])
    assert abs(s_id - s0) <= tol, (s_id, s0, tol)


def hybrid(*args):
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *args], capture_output=True,
                          text=True, timeout=120)


def _record(tmp_path_factory, name, fine_steps):
    """Record case III with linear prediction, 20 samples per cycle, 6 cycles (lockstep)."""
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    path = str(tmp_path_factory.mktemp(name) / f'{name}.mcap')
    run_loop(RunConfig(loop=loop, cycles=6.0, fine_steps=fine_steps), path)
    return path


@pytest.fixture(scope='module')
def good_recording(tmp_path_factory):
    return _record(tmp_path_factory, 'good', 20)


def test_analyze_cli_json(good_recording, tmp_path):
    png = tmp_path / 'a.png'
    p = hybrid('analyze', good_recording, '--json', '--plot', str(png))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for k in ('identified', 'analytic', 'stable', 'timing', 'error'):
        assert k in d
    assert all(len(v) == 2 for v in d['identified']['s'] + d['analytic']['s'])
    assert d['stable'] is True and d['timing']['lost'] == 0
    assert png.read_bytes()[:4] == b'\x89PNG'


@pytest.fixture(scope='module')
def several_chunks(tmp_path_factory):
    """Record a run of several chunks (1 MiB each uncompressed): about 12 000 plant states."""
    return _record(tmp_path_factory, 'long', 100)


def test_analyze_truncated_recovers_and_counts(several_chunks, tmp_path):
    data = open(several_chunks, 'rb').read()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * 0.6)])
    p = hybrid('analyze', str(cut))
    # what could be recovered is analysed, and the verdict says it is not the whole run
    assert p.returncode == 1, p.stderr
    assert 'TRUNCATED' in p.stdout and 'messages recovered' in p.stdout
    assert 'verdict: INCOMPLETE' in p.stdout


@pytest.mark.parametrize('kind', ['missing', 'empty', 'text', 'dir', 'foreign', 'header_only',
                                  'corrupt'])
def test_analyze_bad_files(good_recording, tmp_path, kind):
    path = tmp_path / 'bad.mcap'
    if kind == 'empty':
        path.write_bytes(b'')
    elif kind == 'text':
        path.write_text('hello, not mcap\n')
    elif kind == 'dir':
        path.mkdir()
    elif kind == 'foreign':
        from mcap.writer import Writer
        with open(path, 'wb') as fh:
            w = Writer(fh)
            w.start(profile='ros2', library='someone-else')
            sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
            cid = w.register_channel('/chatter', 'cdr', sid)
            w.add_message(cid, log_time=1, publish_time=1, data=b'\0\1\0\0\3\0\0\0hi\0')
            w.finish()
    elif kind == 'header_only':
        path.write_bytes(open(good_recording, 'rb').read()[:200])
    elif kind == 'corrupt':
        import random
        data = bytearray(open(good_recording, 'rb').read())
        mid = len(data) // 3
        data[mid:mid + 4000] = random.Random(7).randbytes(4000)
        path.write_bytes(bytes(data))
    p = hybrid('analyze', str(path))
    assert 'Traceback' not in p.stderr
    if kind == 'corrupt' and p.stdout:
        # analysed what could be recovered, and said so
        assert 'TRUNCATED' in p.stdout or 'index damaged' in p.stdout
        assert p.returncode == 0 or 'verdict: INCOMPLETE' in p.stdout
        return
    assert p.returncode != 0
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr


@pytest.fixture(scope='module')
def wall_recording(tmp_path_factory, wall_clock):
    d = tmp_path_factory.mktemp('wrec')
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='delay')
    path = str(d / 'wall.mcap')
    run_loop(RunConfig(loop=loop, clock='wall', cycles=1.0, fine_steps=10, time_scale=1.0), path)
    return path


@pytest.mark.parametrize('which', ['lockstep', 'wall'])
@pytest.mark.usefixtures('wall_clock')
def test_replay_republishes(good_recording, wall_recording, which, monkeypatch):
    rec_path = good_recording if which == 'lockstep' else wall_recording
    import rclpy
    from sensor_msgs.msg import JointState
    from hybrid_common.ros import LOOP_QOS
    from hybrid_tools.processes import DomainLock
    with DomainLock() as lock:
        monkeypatch.setenv('ROS_DOMAIN_ID', str(lock.domain))
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        rclpy.init()
        try:
            node = rclpy.create_node('replay_listener')
            from rosgraph_msgs.msg import Clock
            got, clocks = [], []
            node.create_subscription(JointState, '/plant/state', lambda m: got.append(m), LOOP_QOS)
            node.create_subscription(Clock, '/clock', lambda m: clocks.append(m), LOOP_QOS)
            env = dict(os.environ)
            p = subprocess.Popen([sys.executable, '-c',
                                  'import sys; from hybrid_tools.replay import replay; '
                                  f'print(replay({rec_path!r}, rate=5.0, domain={lock.domain}, '
                                  'wait_subscribers=10.0))'],
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True)
            deadline = time.monotonic() + 60
            while p.poll() is None and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            out, err = p.communicate(timeout=10)
            assert p.returncode == 0, err
            rec = read_recording(rec_path)
            assert len(got) == rec.counts['/plant/state']
            assert list(got[0].name)[:2] == ['t', 'Q']
            # /clock follows the problem time (recorded in lockstep: one tick per sample;
            # derived from every state for wall runs)
            assert len(clocks) == rec.counts['/clock' if which == 'lockstep' else '/plant/state']
            last = clocks[-1].clock.sec + clocks[-1].clock.nanosec * 1e-9
            ts = rec.state['t']
            if which == 'lockstep':
                ts = ts[rec.state['sample'] >= 0]
            assert last == pytest.approx(ts.max(), abs=1e-6)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


def _one_by_one(path, monkeypatch):
    """Read ``path`` with every JointState decoded on its own (no batched reading)."""
    from hybrid_tools import recording
    with monkeypatch.context() as m:
        m.setattr(recording, '_matching_rows',
                  lambda msgs, layout, values: np.zeros(len(msgs), dtype=bool))
        return recording.read_recording(path)


def _same_reading(a, b):
    for attr in ('state', 'output', 'applied', 'guard'):
        x, y = getattr(a, attr), getattr(b, attr)
        assert x.keys() == y.keys()
        for k in x:
            assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), (attr, k)
    assert a.counts == b.counts and a.problems == b.problems


@pytest.mark.parametrize('which', ['lockstep', 'wall'])
@pytest.mark.usefixtures('wall_clock')
def test_batched_reading_is_the_one_by_one_reading(good_recording, wall_recording, which,
                                                   monkeypatch):
    # lockstep: the recorder's own encoding of the block rows; wall: the middleware's bytes
    # as received (padding and trailing bytes as the middleware left them)
    from hybrid_tools import recording
    path = good_recording if which == 'lockstep' else wall_recording
    seen = []
    real = recording._matching_rows

    def spy(msgs, layout, values):
        ok = real(msgs, layout, values)
        seen.append((len(msgs), int(ok.sum())))
        return ok
    monkeypatch.setattr(recording, '_matching_rows', spy)
    batched = recording.read_recording(path)
    monkeypatch.undo()
    # the batch took every message of the loop topics: the comparison below compares two ways
    assert sum(n for n, _ in seen) > 100 and all(k == n for n, k in seen)
    _same_reading(batched, _one_by_one(path, monkeypatch))


def _doctored(src, out, change):
    """Copy recording ``src`` to ``out`` with ``change(k, data)`` applied to the k-th state."""
    from hybrid_tools.recording import McapScan
    from mcap.writer import Writer
    scan = McapScan(src)
    with open(out, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='test')
        ids = {}
        for md_name, md in scan.metadata.items():
            w.add_metadata(md_name, md)
        for cid, ch in scan.channels.items():
            sch = scan.schemas[ch.schema_id]
            sid = w.register_schema(sch.name, sch.encoding, sch.data)
            ids[ch.topic] = w.register_channel(ch.topic, ch.message_encoding, sid, ch.metadata)
        states = 0
        for m in scan.messages:
            data = m.data
            if m.topic == '/plant/state':
                states += 1
                data = change(states, data)
            w.add_message(ids[m.topic], log_time=m.log_time, publish_time=m.log_time,
                          data=data, sequence=m.sequence)
        w.finish()
    return str(out)


def test_batched_reading_leaves_odd_messages_to_the_full_decode(good_recording, tmp_path,
                                                                monkeypatch):
    # a copy of the recording with a state whose values are NaN, one with its fields in
    # another order (read by name), and one truncated: the batched and the one-by-one
    # readings agree on all of it
    from hybrid_common.cdr import decode_joint_state, JointStateEncoder

    def change(k, data):
        if k not in (5, 6, 7):
            return data
        if k == 7:
            return data[:40]
        _, names, pos = decode_joint_state(data)
        pos = list(pos)
        if k == 5:
            pos[1] = float('nan')
            return JointStateEncoder(names, 'problem_time').encode(0, 0, pos)
        return JointStateEncoder(names[::-1], 'problem_time').encode(0, 0, pos[::-1])
    out = _doctored(good_recording, tmp_path / 'odd.mcap', change)
    batched = read_recording(out)
    assert '1 non-finite values message(s) on /plant/state skipped' in batched.problems
    assert '1 undecodable message(s) on /plant/state skipped' in batched.problems
    plain = read_recording(good_recording)
    assert batched.state['Q'].size == plain.state['Q'].size - 2
    i = 5                                  # the reordered state, the 6th, after the NaN one
    assert batched.state['Q'][i - 1] == plain.state['Q'][i]
    _same_reading(batched, _one_by_one(out, monkeypatch))


def test_a_state_with_fewer_values_than_names_is_one_line(good_recording, tmp_path):
    # the project's names but one value short: not a layout this project writes
    from hybrid_common.cdr import decode_joint_state
    from hybrid_common.ros import pack
    from hybrid_tools.recording import RecordingError
    from rclpy.serialization import serialize_message

    def change(k, data):
        if k != 3:
            return data
        _, names, pos = decode_joint_state(data)
        return serialize_message(pack(names, list(pos)[:-1], 0.0))
    out = _doctored(good_recording, tmp_path / 'short.mcap', change)
    with pytest.raises(RecordingError, match='a layout this project does not write'):
        read_recording(out)
    p = hybrid('analyze', out)
    assert p.returncode != 0 and 'Traceback' not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
