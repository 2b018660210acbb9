"""
Campaigns refuse up front what would go wrong later, and name their outputs apart (issue 32).

Item 9: an ensemble's folder per compensator is injective in the canonical spec (two specs
that differ only in a sign got one folder), and a compensator named twice is found after the
canonical form (``coeffs:2,-1`` and ``coeffs:2.0,-1.0`` are one).  Item 16: every point of a
sweep or an ensemble is built (its ``LoopConfig`` and ``RunConfig``) before the first starts,
so a point the loop cannot run (a perturbed plant that does not resolve, an excitation above
one point's Nyquist frequency, a delay schedule too steep at one rate) is one line, exit 2,
naming the point; a bad seed or rig noise likewise.  Item 17 (campaign parts): an empty
``--compensators`` and a refused ``--live`` are exit 2, and no exit-2 refusal leaves ``--out``
or its ``runs/`` folder behind.  Item 10's first step in-process: a point whose slot is
free only after the stop never starts.
"""

import os
import signal
import threading
import time

from compensators import LoopConfig
from hybrid_tools import campaign
from hybrid_tools.ensemble import ensemble_path
import pytest

ENSEMBLE = ('ensemble', '--plant', 'rths-benchmark', '--period', '0.0009765625',
            '--excite', 'synthetic:seed=2,pga=0.25,duration=2', '--problem-time', '2.5',
            '--fine-steps', '2', '--points', '2')


def _refused(p, out, *needles):
    """Exit 2, one line on stderr saying ``needles``, no traceback, nothing made at ``out``."""
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('hybrid: error: '), p.stderr
    assert 'internal error' not in p.stderr and 'Traceback' not in p.stderr
    for needle in needles:
        assert needle in p.stderr, p.stderr
    assert not os.path.lexists(out), sorted(os.listdir(out)) if os.path.isdir(out) else out


# ---- item 9: one folder per compensator ---------------------------------------------------

def _canonical(text):
    """Return the canonical spec the ensemble runs ``text`` under (the loop's own parse)."""
    loop = LoopConfig.make(plant='rths-benchmark', period=0.0009765625)
    return loop.for_compensator(text).compensator.spec


SPECS = ['coeffs:2,-1', 'coeffs:2,1', 'coeffs:-2,1', 'coeffs:-2,-1', 'coeffs:2,1,0',
         'coeffs:2.5,-1.5', 'coeffs:25,-15', 'delay', 'ats', 'linear',
         'munroe:taps=2,degree=1,advance=25', 'munroe:taps=2,degree=1,advance=2.5',
         'munroe:taps=3,degree=1,advance=25', 'coeffs:' + ','.join(['1.2345678901234567'] * 12),
         'coeffs:' + ','.join(['1.2345678901234567'] * 11 + ['1.5'])]


def test_every_compensator_of_an_ensemble_has_a_folder_of_its_own(tmp_path):
    specs = sorted({_canonical(s) for s in SPECS})    # distinct canonical specs
    assert len(specs) == 14
    folders = [os.path.dirname(ensemble_path(str(tmp_path), s, 0)) for s in specs]
    assert len(set(folders)) == len(folders), folders
    for f in folders:                                 # one name right under runs/, short
        assert os.path.dirname(f) == str(tmp_path)
        assert len(os.path.basename(f)) <= 100
    # the sign that the old name dropped
    a, b = (ensemble_path('r', _canonical(s), 3) for s in ('coeffs:2,-1', 'coeffs:2,1'))
    assert a != b and a.endswith('p0003.mcap')
    # a name is a function of the spec alone: the same on every call
    assert ensemble_path('r', specs[0], 1) == ensemble_path('r', specs[0], 1)


@pytest.mark.parametrize('comps', ['coeffs:2,-1;coeffs:2.0,-1.0', 'ats;ats',
                                   'munroe:taps=2,degree=1,advance=25;'
                                   'munroe:advance=25.0,taps=2,degree=1'])
def test_a_compensator_named_twice_in_canonical_form_is_refused(hybrid_main, tmp_path, comps):
    out = tmp_path / 'e'
    _refused(hybrid_main(*ENSEMBLE, '--compensators', comps, '--out', out), out, 'twice')


@pytest.mark.parametrize('comps', [';;', ';', ' ; ', ''])
def test_an_ensemble_of_no_compensator_is_refused(hybrid_main, tmp_path, comps):
    out = tmp_path / 'e'
    _refused(hybrid_main(*ENSEMBLE, '--compensators', comps, '--out', out), out,
             '--compensators')


# ---- item 16: every point is built before the first starts --------------------------------

@pytest.mark.parametrize('extra, needles', [
    (('--perturb', 'ke=-1:0'), ('ke=',)),
    (('--perturb', 'ke=1:1e308'), ('ke=',)),
    (('--perturb', 'ke=-1e308:1e308'), ('ke',)),
    (('--seed', '-1'), ('--seed',)),
    (('--seed', str(2 ** 64)), ('--seed',)),
    (('--rig', '{"noise": ["x", 1]}'), ('noise',)),
    (('--rig', '{"noise": [[1], 1]}'), ('noise',)),
    (('--rig', '{"noise": [true, 1]}'), ('noise',)),
])
def test_an_ensemble_that_cannot_run_is_refused_before_anything_is_made(
        hybrid_main, tmp_path, extra, needles):
    out = tmp_path / 'e'
    _refused(hybrid_main(*ENSEMBLE, *extra, '--out', out), out, *needles)


def test_an_ensemble_names_the_point_it_cannot_run(hybrid_main, tmp_path):
    out = tmp_path / 'e'
    p = hybrid_main(*ENSEMBLE, '--perturb', 'ke=-1:0', '--out', out)
    _refused(p, out, 'point 0', 'ke=', 'rths-benchmark')


@pytest.mark.parametrize('args, point', [
    # 6 Hz is below Nyquist at 40 samples per cycle of sdof-actuator, above it at 4
    (('--plant', 'sdof-actuator', '-N', '40,4', '--excite', 'sine:f=6,amp=1'), '4'),
    # a fall of 1 T in 0.5 s is under one period per period at 40, over it at 8
    (('--mq', '-1', '-N', '40,8', '--schedule', 'tau=0:2,0.5:1'), '8'),
])
def test_a_sweep_checks_every_point_before_the_first_starts(hybrid_main, tmp_path, args, point):
    out = tmp_path / 's'
    p = hybrid_main('sweep', *args, '--cycles', '2', '--out', out)
    _refused(p, out, f'{point} samples per cycle')


def test_the_sweep_points_refused_are_those_the_loop_refuses():
    """Independent of the command: the first grid point builds, the second does not."""
    from compensators import ConfigError
    two_pi = 2 * 3.141592653589793
    ok = LoopConfig.make(mq=-1.0, samples_per_cycle=40, compensator='linear',
                         schedule='tau=0:2,0.5:1')
    # the fall is 2 T per second: times the period 2 pi / 8 it is 1.57 T per period (> 1)
    assert (1 - 2) / 0.5 * (two_pi / 40) > -1.0 and (1 - 2) / 0.5 * (two_pi / 8) <= -1.0
    assert ok.samples_per_cycle == pytest.approx(40)
    with pytest.raises(ConfigError):
        ok.with_samples_per_cycle(8)


def test_a_refused_live_address_leaves_no_folder(hybrid_main, tmp_path):
    out = tmp_path / 'new' / 'a.mcap'
    p = hybrid_main('run', '--mq', '-1', '-N', '20', '--live', '70000', '--out', out)
    _refused(p, tmp_path / 'new', '--live')


# ---- item 10, in-process: no point starts once the stop is set ----------------------------

def test_a_point_whose_slot_frees_after_the_stop_never_starts(monkeypatch, tmp_path):
    """
    One slot, three points: the first is running when SIGINT comes (sent from its run).

    The others wait for the slot; it frees only after the stop, so neither may start.  The
    run and the analysis are stand-ins (no process starts); the signal is real and handled
    by the campaign's own handler in this (the main) thread.
    """
    started, handled, waiting = [], threading.Event(), []
    real_take = campaign._Slots.take

    class Noted:
        """A slot's context manager that notes when a point starts waiting for it."""

        def __init__(self, cm):
            self.cm = cm

        def __enter__(self):
            waiting.append(1)
            return self.cm.__enter__()

        def __exit__(self, *exc):
            return self.cm.__exit__(*exc)

    def fake_run_loop(run, path, on_start=None, **kw):
        started.append(path)
        if len(started) == 1:
            deadline = time.monotonic() + 10
            while len(waiting) < 2 and time.monotonic() < deadline:
                time.sleep(0.01)                     # point 1 is waiting for the slot
            time.sleep(0.1)
            os.kill(os.getpid(), signal.SIGINT)      # Ctrl-C while point 0 runs
            deadline = time.monotonic() + 10
            while not handled.is_set() and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(0.2)                          # the waiting points see the free slot
        with open(path, 'w') as fh:
            fh.write('x')
        return {'recording': None, 'outcome': 'done', 'wall_seconds': 0.0}

    def fake_analyze(rec):
        return {'verdict': 'stable', 'stable': True, 'mismatch': [], 'incomplete': [],
                'identified': {'spectral_radius': 0.5, 's': []},
                'analytic': {'spectral_radius': 0.5, 'stable': True, 's': []}}

    real = campaign._StopOnSignal._handler

    def handler(self, signum, frame):
        real(self, signum, frame)
        handled.set()
    monkeypatch.setattr(campaign, 'run_loop', fake_run_loop)
    monkeypatch.setattr(campaign, 'analyze', fake_analyze)
    monkeypatch.setattr(campaign, 'is_verdict', lambda v: True)
    monkeypatch.setattr(campaign._StopOnSignal, '_handler', handler)
    monkeypatch.setattr(campaign._Slots, 'take', lambda self, run: Noted(real_take(self, run)))
    loop = LoopConfig.make(mq=-1.0, samples_per_cycle=20, compensator='linear')
    from compensators import RunConfig
    runs = [RunConfig(loop=loop.with_samples_per_cycle(n)) for n in (20, 21, 22)]
    paths = [str(tmp_path / f'p{k}.mcap') for k in range(3)]
    with pytest.raises(campaign.CampaignInterrupted) as e:
        campaign.run_points(runs, paths, jobs=1, progress=False, reuse=False)
    assert started == paths[:1]
    assert e.value.results[1:] == [None, None]
    assert sorted(os.listdir(tmp_path)) == ['p0.mcap']
