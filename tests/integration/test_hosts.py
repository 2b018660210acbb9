"""
Runs across hosts: every node in a network namespace of its own (``--hosts netns``).

Needs root and iproute2 (skipped with the reason otherwise).  The reference is the same as for
one host: a lockstep run equals ``compensators.sim.simulate`` to 1e-9, whatever the link does
(it waits, so faults cost time, not truth).  After every test no namespace of this project is
left, a killed run included.
"""

import glob
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from compensators import LoopConfig, RunConfig
from compensators.sim import simulate
from hybrid_tools.launch import run_loop
from hybrid_tools.netns import our_namespaces, sweep_stale
from hybrid_tools.processes import sweep_stale_folders
from hybrid_tools.recording import read_recording
import numpy as np
from paths import REPO
from progress import wait_for_states
import pytest

HAVE_NFT = shutil.which('nft') is not None
pytestmark = pytest.mark.usefixtures('netns_root')


@pytest.fixture(autouse=True)
def nothing_left():
    # this process's runs name their namespaces after it (other runs on the machine are not
    # ours to judge); the tests of a separate supervisor check that one's by its pid
    yield
    left = [name for name, pid in our_namespaces() if pid == os.getpid()]
    assert not left, f'namespaces left behind: {left}'


def _run(clock='lockstep', cycles=2.0, **kw):
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=12, compensator='linear')
    return RunConfig(loop=loop, clock=clock, cycles=cycles, fine_steps=10, hosts='netns', **kw)


def _matches_reference(rec, loop):
    out = rec.output
    nj = out['j'].size
    assert nj > 5
    np.testing.assert_array_equal(out['j'], np.arange(nj))
    ref = simulate(loop, nj)
    for ours, theirs in ((out['Q'], ref.q), (out['alpha'], ref.alpha), (out['y'], ref.y)):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * max(np.max(np.abs(theirs)), 1e-300)


@pytest.mark.parametrize('link,canonical', [
    ('', ''),
    pytest.param('loss=5', 'loss=5.0',
                 marks=pytest.mark.skipif(not HAVE_NFT, reason='nftables (nft) is not installed')),
    ('delay=5ms,jitter=5ms,seed=7', 'delay=0.005,jitter=0.005,seed=7'),
])
def test_lockstep_across_namespaces_equals_the_reference(tmp_path, link, canonical):
    # a clean link, 5 % loss both ways, the link emulator's delay and jitter: lockstep waits,
    # so the link costs time and never changes a value
    run = _run(link=link)
    s = run_loop(run, str(tmp_path / 'h.mcap'))
    assert s['outcome'] == 'done'
    rec = read_recording(s['file'])
    assert (rec.config.hosts, rec.config.link) == ('netns', canonical)
    _matches_reference(rec, run.loop)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGKILL])
def test_a_stopped_or_killed_run_leaves_no_namespace(tmp_path, sig):
    out = tmp_path / 'k.mcap'
    # a stable loop and a long run, so that it is still going when the signal comes
    p = subprocess.Popen([sys.executable, '-m', 'hybrid_tools', 'run', '--mq', '-1', '-N', '20',
                          '-c', 'linear', '--cycles', '2000', '--fine-steps', '10', '--hosts',
                          'netns', '--out', str(out)], cwd=REPO, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not [n for n, pid in our_namespaces() if pid == p.pid]:
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
        time.sleep(0.1)
    wait_for_states(str(out), 200, lambda: p.poll() is None)      # the run is under way
    assert p.poll() is None, p.stderr.read()
    p.send_signal(sig)
    p.wait(timeout=60)
    if sig == signal.SIGKILL:
        # nothing can clean up after SIGKILL; the next run (or this sweep) removes them
        assert [n for n, pid in our_namespaces() if pid == p.pid]
        sweep_stale()
        deadline = time.monotonic() + 15          # the nodes die with their parent
        while subprocess.run(['pgrep', '-f', str(out)], capture_output=True).returncode == 0:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        # its temporary folder too: the next run's sweep removes it
        left = glob.glob(os.path.join(tempfile.gettempdir(), f'hybrid-run-{p.pid}-*'))
        assert len(left) == 1
        assert os.path.basename(left[0]) in sweep_stale_folders()
        assert not os.path.exists(left[0])
    assert not [n for n, pid in our_namespaces() if pid == p.pid]


@pytest.mark.skipif(not HAVE_NFT, reason='nftables (nft) is not installed')
@pytest.mark.usefixtures('wall_clock')
def test_wall_run_across_hosts_with_loss_both_ways_completes(tmp_path):
    # the fast-repair profile (hybrid_common.dds) resends a lost sample within milliseconds
    run = _run(clock='wall', cycles=2.0, link='loss=5')
    s = run_loop(run, str(tmp_path / 'w.mcap'))
    assert s['outcome'] == 'done' and s['timing']['lost'] == 0
    tm = s['timing']
    # a lost packet costs a resend, not a period: the realised delay stays within T of tau
    assert tm['delay']['p50'] < run.loop.tau + 0.25 * run.loop.period
    assert tm['delay']['max'] < run.loop.tau + 1.0 * run.loop.period
    # the identified dominant root agrees with the exact model at the realised mean period
    # and delay, within what the timing's own spread moves that root (three standard
    # deviations of the delay and of the sample period, each through the model's
    # sensitivity, plus 2 % for the fit over a short window; the rule of test_analysis's
    # wall run).  The period's spread counts: a frame the machine starts 50 ms late (this
    # virtual machine loses its cores for that long) samples two periods 0.9 and 1.1 T, and
    # left out, such a run once failed by 0.27 against a tolerance of 0.11
    from compensators import roots
    from hybrid_tools.analysis import analyze
    res = analyze(read_recording(s['file']))
    loop, d, p = run.loop, res['timing']['delay'], res['timing']['period']

    def upper(s):                                   # the upper one of a conjugate pair
        return complex(s.real, abs(s.imag))

    def dominant(period, delay):
        r = roots(loop.with_design_pinned(delay / period, period=period))
        return upper(r.s[int(np.argmax(np.abs(r.z)))])
    s0 = dominant(p['mean'], d['mean'])
    hd, hp = max(3.0 * d['std'], 1e-4), max(3.0 * p['std'], 1e-4)
    sens = max(abs(dominant(p['mean'], d['mean'] + hd) - s0),
               abs(dominant(p['mean'], max(d['mean'] - hd, 0.0)) - s0))
    sens += max(abs(dominant(p['mean'] + hp, d['mean']) - s0),
                abs(dominant(p['mean'] - hp, d['mean']) - s0))
    ident = upper(complex(*res['dominant']['identified']))
    assert abs(ident - s0) <= sens + 0.02 * abs(s0), (ident, s0, sens)


@pytest.mark.usefixtures('wall_clock')
def test_an_outage_mid_run_is_survived_and_counted(tmp_path):
    # down for about three periods (T = 0.52 s): at least two sample instants fall inside it,
    # and the later one's newest state is older than T/2 whatever the outage's phase against
    # the samples (with a 0.5 s outage the only late sample could fall 0.19 s in, its state
    # then 0.19-0.24 s old against the T/2 = 0.26 s a late hold needs: it failed under load)
    run = _run(clock='wall', cycles=2.5, link='outage=4:1.5')
    s = run_loop(run, str(tmp_path / 'o.mcap'))       # verified: nothing missing from it
    assert s['outcome'] == 'done' and s['timing']['lost'] == 0
    tm = s['timing']
    # the outputs due during the outage took effect late: the plant held the one before
    assert tm['late_holds'] >= 1
    assert tm['delay']['max'] > run.loop.tau + 0.5 * run.loop.period


def test_a_session_of_nodes_started_on_their_own_hosts(tmp_path):
    # the two-machine recipe of the README, with namespaces for the machines: hybrid params
    # writes the file, start-node runs each node on its host, the recording is the reference
    from hybrid_tools.netns import Netns
    params, record = tmp_path / 'run.yaml', tmp_path / 'session.mcap'
    p = subprocess.run([sys.executable, '-m', 'hybrid_tools', 'params', '--mq', '-1', '-N', '12',
                        '-c', 'linear', '--cycles', '2', '--fine-steps', '10', '--out',
                        str(params), '--record', str(record)], capture_output=True, text=True,
                       cwd=REPO, timeout=60)
    assert p.returncode == 0, p.stderr
    procs = {}
    with Netns(233, ['plant', 'computer', 'recorder']) as net:
        try:
            for role in ('recorder', 'computer', 'plant'):
                procs[role] = subprocess.Popen(
                    net.prefix(role) + [os.path.join(REPO, 'scripts', 'start-node'), role,
                                        '--params', str(params), '--domain', '231'],
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            deadline = time.monotonic() + 120
            while any(q.poll() is None for q in procs.values()):
                assert time.monotonic() < deadline, {r: q.poll() for r, q in procs.items()}
                time.sleep(0.2)
        finally:
            for q in procs.values():
                if q.poll() is None:
                    q.kill()
                    q.wait()
    # every node ended by itself, with success
    assert {r: q.returncode for r, q in procs.items()} == dict.fromkeys(procs, 0)
    rec = read_recording(str(record))
    from hybrid_tools.outcome import check_outcome
    assert check_outcome(rec.config, rec) == []
    _matches_reference(rec, rec.config.loop)


@pytest.mark.usefixtures('wall_clock')
def test_added_delay_beyond_the_margin_destabilises_as_predicted(tmp_path):
    # linear prediction on M_Q = -1 at 20 samples/cycle: stable, with a delay margin of 1.58 T
    # (hybrid margin); the link emulator adds 2.5 T (wall time scale 2: T = 0.157 s of wall
    # time) and the loop grows, while 0.3 T of added delay leaves it stable
    from compensators.rates import delay_margin
    from hybrid_tools.analysis import analyze
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    margin = delay_margin(loop).extra_delay_over_t
    assert 1.5 < margin < 1.7
    wall_t = loop.period / 2.0
    out = {}
    for name, extra in (('small', 0.3), ('large', 2.5)):
        run = RunConfig(loop=loop, clock='wall', time_scale=2.0, cycles=4.0, fine_steps=10,
                        hosts='netns', link=f'delay={extra * wall_t!r},dir=to_plant')
        s = run_loop(run, str(tmp_path / f'{name}.mcap'))
        assert s['outcome'] in ('done', 'overload') and s['timing']['lost'] == 0
        res = analyze(read_recording(s['file']))
        realised = (res['timing']['delay']['mean'] - loop.tau) / loop.period
        assert extra <= realised < extra + 0.5           # the emulator's delay, and a little
        out[name] = res
    small, large = out['small'], out['large']
    assert not small['delay_margin']['exceeded'] and large['delay_margin']['exceeded']
    assert small['analytic_realised']['stable'] and not large['analytic_realised']['stable']
    assert small['identified']['spectral_radius'] < 1.0 < large['identified']['spectral_radius']


@pytest.mark.usefixtures('wall_clock')
def test_a_drifting_link_delay_moves_the_realised_delay(tmp_path):
    # the link's latency rises from none to one period (wall) over 6 s after its first
    # message: the realised delay of the outputs follows it, from tau to tau + T
    from hybrid_tools.adaptreport import delay_track
    loop = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='delay')
    wall_t = loop.period / 2.0
    run = RunConfig(loop=loop, clock='wall', time_scale=2.0, cycles=4.0, fine_steps=10,
                    hosts='netns', link=f'delay=0:0/6:{wall_t!r},dir=to_plant')
    s = run_loop(run, str(tmp_path / 'drift.mcap'))
    assert s['outcome'] == 'done' and s['timing']['lost'] == 0
    tr = delay_track(read_recording(s['file']))
    ok = np.isfinite(tr['delay'])
    t, extra = tr['t'][ok], tr['delay'][ok] / loop.period - 1.0
    early, late = extra[t < 3.0], extra[t > 16.0]
    assert early.size >= 5 and late.size >= 20
    assert np.median(early) < 0.3
    assert 0.85 < np.median(late) < 1.4


@pytest.mark.skipif(not HAVE_NFT, reason='nftables (nft) is not installed')
@pytest.mark.usefixtures('wall_clock')
def test_best_effort_loop_readers_under_loss(tmp_path):
    # the plant takes what arrives and never waits for a resend; the recorder still reads
    # every message reliably, so the recording is whole and says what the plant missed
    run = _run(clock='wall', cycles=2.0, link='loss=5', loop_reader='best_effort')
    s = run_loop(run, str(tmp_path / 'b.mcap'))
    assert s['outcome'] == 'done' and s['timing']['lost'] == 0
    tm = s['timing']
    assert tm['delay']['max'] < run.loop.tau + 0.5 * run.loop.period   # never a late hold
    assert tm['late_holds'] == 0
