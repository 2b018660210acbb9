"""A wall run's stale samples: those after the plant stopped are its end, the others count."""

from types import SimpleNamespace

from compensators import LoopConfig
from compensators.runconfig import RunConfig
from hybrid_common import topics as tp
from hybrid_tools.outcome import check_outcome
import numpy as np
import pytest

LOOP = LoopConfig.make(-1.0, -1.0, samples_per_cycle=16, compensator='quadratic')
RUN = RunConfig(loop=LOOP, clock='wall', cycles=4.0, fine_steps=10, time_scale=4.0)


def _recording(seqs, stale, plant_t, last_seq):
    """Return a finished wall run as check_outcome reads it: outputs j = 0.. of ``seqs``."""
    n = len(seqs)
    plant = {'node': tp.PLANT, 'state': 'guard_stop' if plant_t < RUN.t_end else 'done',
             't': plant_t, 'last_state_seq': last_seq, 'last_applied_seq': n - 1}
    comp = {'node': tp.COMPUTER, 'state': 'final', 'outputs': n, 'missed': 0, 'stale': stale}
    rec = SimpleNamespace(damage=[], config=RUN, status=[plant, comp], counts={},
                          output={'j': np.arange(n, dtype=float),
                                  'state_seq': np.array(seqs, dtype=float),
                                  't_sample': LOOP.period * np.arange(n)})
    msgs = {topic: {'lost': 0, 'extra': 0, 'received': k}
            for topic, k in tp.sent_counts(plant, comp, 'wall').items()}
    return rec, {'messages': msgs}


def _stale_said(problems):
    return [p for p in problems if 'stale' in p]


@pytest.mark.parametrize('seqs, stale, said', [
    # the guard stopped the plant at its state 12: the computer's next sample found it again
    # and was never released (the case of test_stop_policy_in_a_wall_run on a loaded machine)
    ([0, 10, 12], 1, []),
    # ... or was released with the plant's last state: still the plant's end
    ([0, 10, 12, 12], 1, []),
    # a repeat of an earlier state is a late state whatever ended the run
    ([0, 10, 10, 12], 2, ['the computer sampled a stale plant state 1 times']),
    ([0, 10, 10, 12, 12], 2, ['the computer sampled a stale plant state 1 times']),
])
def test_a_plant_that_stopped_early_excuses_the_samples_after_its_end(seqs, stale, said):
    rec, tm = _recording(seqs, stale, plant_t=0.5, last_seq=12)
    assert _stale_said(check_outcome(RUN, rec, tm)) == said


@pytest.mark.parametrize('seqs, stale', [([0, 10, 12], 1), ([0, 10, 12, 12], 1)])
def test_a_plant_that_ran_to_its_end_excuses_nothing(seqs, stale):
    rec, tm = _recording(seqs, stale, plant_t=RUN.t_end, last_seq=12)
    assert _stale_said(check_outcome(RUN, rec, tm)) == [
        f'the computer sampled a stale plant state {stale} times']
