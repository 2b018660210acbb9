"""
The attacks of issue 7 as test cases.

Load, stopped and killed processes, existing and concurrent outputs, damaged and edited
files, cut files in replay.  Every run is a real three-process run over DDS on its own ROS
domain.

Reference values: compensators.sim.simulate (a lockstep run equals it to 1e-9 relative).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

from compensators import LoopConfig, RunConfig
from compensators.sim import simulate
from hybrid_common.files import OutputError
from hybrid_tools.analysis import analyze
from hybrid_tools.errors import RunFailed, RunIncomplete
from hybrid_tools.integrity import sequence_check
from hybrid_tools.launch import run_loop
from hybrid_tools.outcome import check_outcome
from hybrid_tools.recording import McapScan, read_recording
import numpy as np
from progress import when_recorded
import pytest
from tinyfs import tiny_filesystem

pytestmark = pytest.mark.usefixtures('nodes')


def make_run(comp='linear', n=20.0, cycles=2.0, clock='lockstep', fine=20, **kw):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=n, compensator=comp)
    return RunConfig(loop=loop, clock=clock, cycles=cycles, fine_steps=fine, **kw)


def assert_whole_and_exact(path, run):
    rec = read_recording(path)
    assert check_outcome(run, path) == []
    for cols in (rec.state, rec.output, rec.applied):
        assert sequence_check(cols['seq']).clean
    assert rec.counts['/plant/state'] == run.n_states
    assert rec.counts['/clock'] == run.n_samples        # one tick per sample instant
    out = rec.output
    ref = simulate(run.loop, out['j'].size)
    np.testing.assert_array_equal(out['j'], np.arange(out['j'].size))
    for ours, theirs in ((out['Q'], ref.q), (out['alpha'], ref.alpha), (out['y'], ref.y)):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * max(np.max(np.abs(theirs)), 1e-300)
    return rec


def hogs(n=2, seconds=180):
    return [subprocess.Popen([sys.executable, '-c',
                              f'import time\nt=time.time()+{seconds}\nwhile time.time()<t: pass'])
            for _ in range(n)]


def test_lockstep_records_every_message_under_two_cpu_hogs(tmp_path):
    # 20 000 states at 50 per sample: before the barrier 1-5 % of these were lost under load
    run = make_run(n=20.0, cycles=20.0, fine=50)
    hs = hogs()
    try:
        s = run_loop(run, str(tmp_path / 'load.mcap'))
    finally:
        for h in hs:
            h.kill()
            h.wait()
    assert s['outcome'] == 'done' and s['problems'] == []
    assert_whole_and_exact(s['file'], run)


@pytest.mark.parametrize('name', ['digital_computer', 'analog_plant', 'hybrid_recorder'])
def test_lockstep_survives_a_stop_longer_than_the_dds_lease(tmp_path, name):
    # stopped 22 s (past Fast DDS's 20 s participant lease: the peers drop and rematch it);
    # the transient-local history and de-duplication make the run whole and exact.  The run
    # is long (4 000 samples: several seconds even at lockstep's full speed), so the stop
    # falls inside it, which the receipt times must show
    run = make_run(n=20.0, cycles=200.0, fine=20)
    path, holder = str(tmp_path / 's.mcap'), {}
    s = run_loop(run, path, on_start=when_recorded(
        path, 2000, name, [(0.0, signal.SIGSTOP), (22.0, signal.SIGCONT)], holder))
    assert 'error' not in holder, holder
    assert s['outcome'] == 'done'
    rec = assert_whole_and_exact(s['file'], run)
    assert np.max(np.diff(rec.state['log_time'])) > 15.0     # the stop, in the middle


def test_watchdog_names_the_stopped_process(tmp_path):
    run = make_run(n=20.0, cycles=600.0, fine=20)    # far longer than the 3 s before the stop
    path, holder = tmp_path / 'w.mcap', {}
    t0 = time.monotonic()
    with pytest.raises(RunFailed) as ei:
        run_loop(run, str(path), stall_timeout=4.0, on_start=when_recorded(
            str(path), 1000, 'digital_computer', [(0.0, signal.SIGSTOP)], holder))
    assert 'error' not in holder, holder
    msg = str(ei.value)
    assert msg.startswith('digital_computer made no progress') and 'stopped' in msg, msg
    assert 'waiting for digital_computer' in msg
    assert time.monotonic() - t0 < 60
    assert read_recording(str(path)).counts['/plant/state'] > 0       # kept, readable


@pytest.mark.parametrize('name,needle', [('digital_computer', 'missed'),
                                         ('analog_plant', 'stale'),
                                         ])
@pytest.mark.usefixtures('wall_clock')
def test_wall_run_with_a_stopped_node_is_not_done(tmp_path, name, needle):
    run = make_run(n=20.0, cycles=2.0, clock='wall', fine=20, time_scale=2.0)
    path = str(tmp_path / 'w.mcap')
    holder = {}
    with pytest.raises(RunIncomplete) as ei:
        run_loop(run, path, on_start=when_recorded(
            path, 200, name, [(0.0, signal.SIGSTOP), (3.0, signal.SIGCONT)], holder))
    assert 'error' not in holder, holder
    assert needle in str(ei.value)
    a = analyze(read_recording(path))
    assert a['verdict'] == 'INCOMPLETE' and a['incomplete']
    assert not a['stretch']['whole']


@pytest.mark.usefixtures('wall_clock')
def test_wall_run_with_the_computer_stopped_for_good_fails(tmp_path):
    run = make_run(n=20.0, cycles=2.0, clock='wall', fine=20, time_scale=2.0)
    path, holder = str(tmp_path / 'w.mcap'), {}
    with pytest.raises(RunFailed, match='digital_computer made no progress .*stopped'):
        run_loop(run, path, stall_timeout=3.0, on_start=when_recorded(
            path, 200, 'digital_computer', [(0.0, signal.SIGSTOP)], holder))
    assert 'error' not in holder, holder


def test_existing_recording_is_kept_and_two_runs_to_one_file(tmp_path):
    path = tmp_path / 'r.mcap'
    path.write_bytes(b'precious')
    with pytest.raises(OutputError, match='already exists'):
        run_loop(make_run(cycles=0.5), str(path))
    assert path.read_bytes() == b'precious'
    path.unlink()
    runs = [make_run(n=20.0, cycles=20.0), make_run(n=25.0, cycles=20.0)]
    res = [None, None]

    def go(i):
        try:
            res[i] = run_loop(runs[i], str(path))
        except (RunFailed, OutputError) as e:
            res[i] = e
    th = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    th[0].start()
    time.sleep(0.5)
    th[1].start()
    for t in th:
        t.join(timeout=180)
    ok = [r for r in res if isinstance(r, dict)]
    bad = [r for r in res if not isinstance(r, dict)]
    assert len(ok) == 1 and len(bad) == 1, res
    assert 'another run is writing' in str(bad[0])
    rec = read_recording(str(path))
    assert rec.config == runs[res.index(ok[0])]
    assert ok[0]['messages']['/plant/state'] == rec.counts['/plant/state']


def test_cli_refuses_existing_out_and_force_replaces_a_symlink_not_its_target(tmp_path):
    target = tmp_path / 'target.mcap'
    target.write_bytes(b'target')
    link = tmp_path / 'link.mcap'
    link.symlink_to(target)
    base = [sys.executable, '-m', 'hybrid_tools', 'run', '--mq', '-1', '-N', '20',
            '--cycles', '0.5', '--fine-steps', '5', '--out', str(link)]
    p = subprocess.run(base, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and 'already exists' in p.stderr and len(p.stderr.splitlines()) == 1
    p = subprocess.run(base + ['--force'], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert not link.is_symlink() and target.read_bytes() == b'target'
    assert read_recording(str(link)).counts['/plant/state'] > 0


# ---- damaged and edited recordings ------------------------------------------------------

@pytest.fixture(scope='module')
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp('good')
    run = make_run(n=20.0, cycles=6.0, fine=20)
    path = str(d / 'good.mcap')
    run_loop(run, path)
    return path


def rewrite(src, dst, config=None, drop=None, edit=None):
    """
    Copy a recording, optionally with another run configuration or without some messages.

    ``edit(message)`` may return other CDR bytes for a message.
    """
    from mcap.writer import Writer
    scan = McapScan(src)
    meta = dict(scan.metadata['hybrid_run'])
    if config is not None:
        meta['config'] = json.dumps(config, sort_keys=True)
    with open(dst, 'wb') as fh:
        w = Writer(fh, enable_data_crcs=True)
        w.start(profile='ros2', library='test')
        w.add_metadata('hybrid_run', meta)
        sids, cids = {}, {}
        for cid, ch in sorted(scan.channels.items()):
            sch = scan.schemas[ch.schema_id]
            if sch.id not in sids:
                sids[sch.id] = w.register_schema(sch.name, sch.encoding, sch.data)
            cids[ch.topic] = w.register_channel(ch.topic, ch.message_encoding, sids[sch.id],
                                                dict(ch.metadata))
        for i, m in enumerate(scan.messages):
            if drop is not None and drop(m, i):
                continue
            data = m.data if edit is None else edit(m)
            w.add_message(cids[m.topic], log_time=m.log_time, publish_time=m.log_time,
                          data=data, sequence=m.sequence)
        w.finish()


@pytest.mark.parametrize('edit', [{'period': 0.2}, {'compensator': 'quadratic'},
                                  {'clock': 'wall'}, {'mq': -0.5}, {'overload': 50.0},
                                  {'fine_steps': 10}, {'alpha0': 0.5}, {'q0': 0.1}])
def test_edited_configuration_is_a_mismatch(good, tmp_path, edit):
    cfg = read_recording(good).config.to_dict()
    cfg.update(edit)
    path = str(tmp_path / 'e.mcap')
    rewrite(good, path, config=cfg)
    a = analyze(read_recording(path))
    assert a['verdict'] == 'MISMATCH' and a['mismatch'], a['mismatch']


def test_a_configuration_that_is_not_an_object_is_one_line(cli, good, tmp_path):
    path = str(tmp_path / 'l.mcap')
    rewrite(good, path)
    from mcap.writer import Writer                       # the same file, its config a list
    scan = McapScan(path)
    meta = dict(scan.metadata['hybrid_run'], config='[1, 2]')
    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='test')
        w.add_metadata('hybrid_run', meta)
        w.finish()
    p = cli('analyze', path)
    assert p.returncode == 1 and 'internal error' not in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and 'not an object' in p.stderr


@pytest.mark.parametrize('what', ['status', 'tail', 'head'])
def test_missing_parts_make_the_verdict_incomplete(cli, good, tmp_path, what):
    n_state = read_recording(good).counts['/plant/state']
    drops = {'status': lambda m, i: m.topic == '/run/status',
             'tail': lambda m, i: m.topic == '/plant/state' and m.sequence >= n_state - 50,
             'head': lambda m, i: m.topic == '/plant/state' and m.sequence < 30}
    path = str(tmp_path / 'd.mcap')
    rewrite(good, path, drop=drops[what])
    a = analyze(read_recording(path))
    assert a['verdict'] == 'INCOMPLETE', a['incomplete']
    if what != 'status':
        assert a['timing']['messages']['/plant/state']['lost'] in (30, 50)
    p = cli('analyze', path)
    assert p.returncode == 1 and 'verdict: INCOMPLETE' in p.stdout, p.stdout + p.stderr


def test_gap_is_never_fitted_across(good, tmp_path):
    # outputs 40..59 removed: identification uses the longest clean stretch and says so
    path = str(tmp_path / 'g.mcap')
    rewrite(good, path, drop=lambda m, i: m.topic == '/computer/output' and 40 <= m.sequence < 60)
    a = analyze(read_recording(path))
    assert a['verdict'] == 'INCOMPLETE'
    st = a['stretch']
    assert not st['whole'] and (st['last_j'] < 40 or st['first_j'] >= 60)
    assert a['dominant']['relative'] < 1e-6          # what is fitted is still exact


def _records(data):
    """(opcode, start, length) of the top-level records of an MCAP byte string."""
    off, out = 8, []
    while off + 9 <= len(data) - 8:
        op = data[off]
        ln = int.from_bytes(data[off + 1:off + 9], 'little')
        out.append((op, off, ln))
        off += 9 + ln
    return out


def test_damaged_chunk_with_zeroed_crc_is_never_read_as_data(cli, good, tmp_path):
    data = bytearray(open(good, 'rb').read())
    op, off, ln = next(r for r in _records(data) if r[0] == 0x06)        # the chunk
    data[off + 9 + 24:off + 9 + 28] = b'\0\0\0\0'                       # its CRC zeroed
    mid = off + 9 + ln // 2
    data[mid:mid + 64] = bytes(64)                                       # and damage inside
    path = tmp_path / 'z.mcap'
    path.write_bytes(bytes(data))
    p = cli('analyze', str(path), timeout=60)
    assert p.returncode != 0 and 'Traceback' not in p.stderr
    assert 'inf' not in p.stdout and 'e+177' not in p.stdout


def test_index_damage_is_reported_as_such(good, tmp_path):
    data = bytearray(open(good, 'rb').read())
    op, off, ln = next(r for r in _records(data) if r[0] == 0x07)        # a message index
    data[off + 9 + 6:off + 9 + ln] = os.urandom(ln - 6)
    path = tmp_path / 'i.mcap'
    path.write_bytes(bytes(data))
    rec = read_recording(str(path))
    n = read_recording(good).messages_used
    assert rec.index_damaged and not rec.truncated and rec.messages_used == n
    assert any(f'all {n} messages read' in p for p in rec.problems), rec.problems
    assert analyze(rec)['verdict'] == 'stable'


def test_recordings_from_before_the_compensator_field_still_read(good, tmp_path):
    # outputs written before the fallback existed had no 'compensator' entry: the law is 0
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    def strip(m):
        if m.topic != '/computer/output':
            return m.data
        msg = deserialize_message(m.data, JointState)
        keep = [i for i, n in enumerate(msg.name) if n != 'compensator']
        assert len(keep) == len(msg.name) - 1
        msg.name = [msg.name[i] for i in keep]
        msg.position = [msg.position[i] for i in keep]
        return serialize_message(msg)
    path = str(tmp_path / 'old.mcap')
    rewrite(good, path, edit=strip)
    old, new = read_recording(path), read_recording(good)
    assert np.array_equal(old.output['compensator'], np.zeros(new.output['j'].size))
    a, b = analyze(old), analyze(new)
    assert a['verdict'] == b['verdict'] == 'stable' and a['mismatch'] == []
    assert a['identified']['z'] == b['identified']['z']


def test_foreign_joint_state_layout_is_one_line(cli, good, tmp_path):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.name = ['x', 'y']
    m.position = [1.0]
    bad = serialize_message(m)
    path = str(tmp_path / 'f.mcap')
    scan = McapScan(good)
    from mcap.writer import Writer
    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='test')
        w.add_metadata('hybrid_run', scan.metadata['hybrid_run'])
        ch = next(c for c in scan.channels.values() if c.topic == '/plant/state')
        sch = scan.schemas[ch.schema_id]
        sid = w.register_schema(sch.name, 'ros2msg', sch.data)
        cid = w.register_channel('/plant/state', 'cdr', sid)
        w.add_message(cid, log_time=1, publish_time=1, data=bad, sequence=0)
        w.finish()
    p = cli('analyze', path)
    assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1
    assert 'layout' in p.stderr and 'Traceback' not in p.stderr


@pytest.mark.parametrize('cut', [0.13, 0.37, 0.55, 0.81, 0.97, -40])
def test_replay_of_a_cut_file_is_honest(cli, good, tmp_path, cut):
    # a fraction of the file, or (negative) that many bytes short: inside the summary, where
    # every message is still there; a cut file is exit 1 all the same (it exited 0)
    data = open(good, 'rb').read()
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[:int(len(data) * cut)] if cut > 0 else data[:cut])
    from hybrid_tools.processes import DomainLock
    with DomainLock() as lock:
        p = cli('replay', str(path), '--rate', '50', '--wait', '0', '--domain', str(lock.domain),
                timeout=120)
    assert 'Traceback' not in p.stderr
    assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert 'replayed the' in p.stderr or 'nothing could be recovered' in p.stderr, p.stderr
    if cut < 0:
        n = read_recording(good).messages_used
        assert f'replayed the {n} sound messages' in p.stderr, p.stderr


def test_full_disk_is_one_line_and_keeps_what_was_written(cli, tmp_path):
    # a 256 KiB file system of our own: the recorder runs out of space mid-run
    with tiny_filesystem(tmp_path / 'tiny', '256k') as mnt:
        out = mnt / 'full.mcap'
        p = cli('run', '-c', 'linear', '--mq', '-1', '-N', '20', '--cycles', '20',
                '--out', str(out), timeout=180)
        assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert 'No space left on device' in p.stderr and 'Traceback' not in p.stderr
        rec = read_recording(str(out))                 # what was flushed, put in place
        assert rec.truncated and rec.counts['/plant/state'] > 0
