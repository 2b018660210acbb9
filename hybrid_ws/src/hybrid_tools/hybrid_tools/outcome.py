"""
Whether a finished run is all there: the recording against what every publisher sent.

A run is ``done`` (or ``overload``) only when the recording holds every message the plant,
the computer and the guard report having sent, the computer answered every sample, and (wall
clock) no frame was missed or sampled stale, unless link faults make those the expected effect.
"""

from hybrid_common import topics as tp

from .analysis import final_reports, guard_final, timing
from .recording import read_recording, RecordingError

__all__ = ['check_outcome', 'stale_after_the_plant_stopped']


def stale_after_the_plant_stopped(run, rec, plant, stale):
    """
    Count the ``stale`` samples of a wall run's computer that found the plant stopped.

    A plant that ends the run early (the guard's stop, an overload) publishes no state after
    its last one; the computer's samples until it hears of the end find that state again,
    which is the plant's end, not a late state.  Those are the samples counted stale that
    either left no output in the recording (the run ended before their release) or used the
    plant's last state (``last_state_seq`` of its final status); a repeat of any earlier
    state is a stale sample, and a plant that ran to its end excuses none.
    """
    t_plant = plant.get('t', run.t_end)
    if not stale or t_plant >= run.t_end - 0.5 * run.fine_time(1) or \
            'state_seq' not in rec.output or 'last_state_seq' not in plant:
        return 0
    j = rec.output['j']
    seq = rec.output['state_seq'][j.argsort()]
    again = seq[1:][seq[1:] == seq[:-1]]
    real = int((again != plant['last_state_seq']).sum())
    return max(0, stale - real)


def check_outcome(run, rec, tm=None, effects=None):
    """
    List what the recording of a finished run lacks (one-line problems; empty: complete).

    ``rec`` is a :class:`~hybrid_tools.recording.Recording` or the path of one (``tm``: its
    ``analysis.timing`` when the caller has it).  Compares the
    recording with the publishers' final counters (the plant's done/overload status, the
    computer's final report), the computer's outputs with the samples taken, and (wall clock)
    the frames the computer missed or sampled without a fresh state.  A run with link faults
    misses frames and samples stale states by design: those go to ``effects`` (a list the
    caller passes) instead, counted, while a message missing from the recording is still a
    problem.
    """
    if isinstance(rec, str):
        try:
            rec = read_recording(rec)
        except RecordingError as e:
            return [str(e)]
    problems = list(rec.damage)
    mine, theirs = run.to_dict(), rec.config.to_dict()
    if mine != theirs:
        key = next(k for k in sorted(set(mine) | set(theirs)) if mine.get(k) != theirs.get(k))
        got, want = str(theirs.get(key))[:60], str(mine.get(key))[:60]
        problems.append(f"the recording's run configuration is not the one started ({key}: "
                        f'{got!r}, started with {want!r})')
    plant, comp = final_reports(rec)
    if plant is None:
        problems.append('no done/overload status from the plant in the recording')
        return problems
    if comp is None:
        problems.append('no final report from the digital computer in the recording')
    guard = guard_final(rec)
    if run.guard and guard is None:
        problems.append('no final report from the stability guard in the recording')
    checked = (tm or timing(rec))['messages']       # sequence counters against what was sent
    for topic, n in tp.sent_counts(plant, comp, run.clock, guard).items():
        if topic in checked:
            chk = checked[topic]
            if chk['lost'] or chk['extra']:
                extra = f', {chk["extra"]} unexpected' if chk['extra'] else ''
                problems.append(f'{topic}: recorded {chk["received"]} of {n} sent '
                                f'({chk["lost"]} lost{extra})')
        elif rec.counts.get(topic, 0) != n:
            problems.append(f'{topic}: recorded {rec.counts.get(topic, 0)} of {n} sent')
    if comp is None:
        return problems
    outs = comp['outputs']
    if guard is not None and guard.get('reports') != outs:
        problems.append(f'the stability guard judged {guard.get("reports")} of {outs} samples')
    if run.clock == 'lockstep':
        if outs != plant.get('samples', outs):
            problems.append(f'the computer answered {outs} of {plant["samples"]} samples')
        return problems
    # wall clock: the computer's frame starts when it first sees the plant, some time into the
    # plant's run; count the frames from there (the problem time of its first sample)
    loop = run.loop
    t_end = min(plant.get('t', run.t_end), run.t_end)
    t_first = float(rec.output['t_sample'].min()) if rec.output['t_sample'].size else 0.0
    # the samples whose release, with the delay in force at each, falls within the run
    expected = loop.outputs_due(t_end, t_first)
    timing_problems = []
    if outs < expected - 1:
        timing_problems.append(f'the computer released {outs} of about {expected} outputs')
    if comp.get('missed', 0):
        timing_problems.append(f'the computer missed {comp["missed"]} sample frames')
    stale = comp.get('stale', 0)
    stale -= stale_after_the_plant_stopped(run, rec, plant, stale)
    if stale > 0:
        timing_problems.append(f'the computer sampled a stale plant state {stale} times')
    if run.link_faults is not None and effects is not None:
        effects.extend(timing_problems)
    else:
        problems.extend(timing_problems)
    return problems
