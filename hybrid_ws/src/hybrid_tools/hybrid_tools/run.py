"""`hybrid run`: plant, computer and recorder as separate processes on a private domain.

The supervisor starts the three processes, watches their progress (each node rewrites a
progress file; a process whose counter stops for ``stall_timeout`` seconds is named, with
what the plant was waiting for and whether the process is stopped), stops them, and then
checks the outcome against the recording: every process's exit, the computer's outputs
against the samples taken, and the recording's counts against every publisher's final
counters.  A run is ``done`` (or ``overload``) only when all of it is there.
"""

import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time

from compensators import RunConfig
from hybrid_common import topics as tp
from hybrid_common.files import OutputError, check_output, finalize, partial_in_use, partial_path
from hybrid_common.progress import read_progress

from .errors import ToolError
from .procs import DomainLock, describe_exit, node_command, process_state, ros_env, start_node, \
    stop_process

__all__ = ['run_loop', 'RunFailed', 'RunIncomplete', 'write_params', 'NODES', 'check_outcome']

#: process name, module, ROS node name
NODES = (('recorder', 'hybrid_recorder.recorder_node', 'hybrid_recorder'),
         ('digital_node', 'digital_node.computer_node', 'digital_computer'),
         ('analog_node', 'analog_node.plant_node', 'analog_plant'))

#: seconds without progress after which a process is declared stalled
STALL_TIMEOUT = 60.0


class RunFailed(ToolError):
    """A node died, stalled or the run is incomplete; the message says which and how."""


class RunIncomplete(RunFailed):
    """The run ended but the recording or the outputs are short of what was sent."""


def write_params(path, run, run_id, output, progress_dir=None, force=False):
    """The one parameters file every node of the run reads (YAML, wildcard node name)."""
    d = run.to_dict()
    lines = ['/**:', '  ros__parameters:']
    for k, v in d.items():
        lines.append(f'    {k}: {json.dumps(v, ensure_ascii=False)}')
    lines.append(f'    run_id: {json.dumps(run_id, ensure_ascii=False)}')
    lines.append(f'    output: {json.dumps(output, ensure_ascii=False)}')
    lines.append(f'    force: {"true" if force else "false"}')
    for _, _, node in NODES:
        sect = []
        if progress_dir:
            sect.append(f'    progress_file: '
                        f'{json.dumps(os.path.join(progress_dir, node + ".json"), ensure_ascii=False)}')
        if node == 'digital_computer' and run.clock == 'lockstep':
            # the computer lives in problem time: its ROS clock follows the plant's /clock
            sect.append('    use_sim_time: true')
        if sect:
            lines += [f'/{node}:', '  ros__parameters:'] + sect
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(lines) + '\n')


def run_loop(run: RunConfig, out, log_dir=None, domain=None, on_start=None, force=False,
             stall_timeout=STALL_TIMEOUT, verify=True):
    """Run the distributed loop once and return a summary dict.

    Parameters
    ----------
    run : RunConfig
    out : str
        MCAP file to write.  It must not exist (unless ``force``); it appears only when the
        recorder has finished (or, if the recorder died, with what it had flushed).
    log_dir : str, optional
        Where the node logs go.  By default they live in a temporary folder that is removed
        after a successful run; after a failed or interrupted one they are moved beside the
        recording (``<out>.logs-XXXX``), and the error names that folder.
    stall_timeout : float
        Wall seconds a process may go without progress before the run is declared stalled.
    on_start : callable, optional
        Called with the dict of Popen objects once all are started (used by kill tests).
    verify : bool
        Check the recording against the publishers' final counters (default).

    Raises
    ------
    OutputError
        ``out`` exists, is being written by another run, or cannot be written (nothing started).
    RunFailed
        A node died or stalled, or (:class:`RunIncomplete`) the recording or the outputs are
        short; the other nodes are stopped and the recording written so far is kept.
    """
    out = os.path.abspath(out)
    check_output(out, force)
    tmp = tempfile.mkdtemp(prefix='hybrid-run-')
    logs = _Logs(log_dir or tmp, out, kept=log_dir is not None)
    run_id = os.path.basename(out)
    params = os.path.join(tmp, 'params.yaml')
    write_params(params, run, run_id, out, progress_dir=tmp, force=force)
    t_start = time.monotonic()
    old_term = None
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _term_as_interrupt)
    ok = False
    try:
        s = _run(run, out, logs, tmp, params, t_start, domain, on_start, force, stall_timeout,
                 verify)
        ok = True
        return s
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if not ok:
            logs.keep()
        shutil.rmtree(tmp, ignore_errors=True)


class _Logs:
    """The node logs of one run: kept beside the recording only when the run failed."""

    def __init__(self, folder, out, kept):
        self.folder, self.out, self.kept = folder, out, kept

    def path(self, name):
        return os.path.join(self.folder, f'{name}.log')

    def keep(self):
        """Move the logs beside the recording (once); returns where they are."""
        if not self.kept:
            self.kept = True
            try:
                dest = tempfile.mkdtemp(prefix=os.path.basename(self.out) + '.logs-',
                                        dir=os.path.dirname(self.out))
                for f in os.listdir(self.folder):
                    if f.endswith('.log'):
                        shutil.move(os.path.join(self.folder, f), dest)
                self.folder = dest
            except OSError:
                pass            # the logs stay where they are (and are named there)
        return self.folder

    def note(self):
        """' (logs in X; recording: OUT)', keeping the logs."""
        return f' (logs in {self.keep()}; recording: {self.out})'


def _term_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def _run(run, out, logs_at, tmp, params, t_start, domain, on_start, force, stall_timeout, verify):
    with DomainLock(domain) as lock:
        env = ros_env(lock.domain)
        procs, logs = {}, {}
        try:
            for name, module, _ in NODES:
                logs[name] = open(logs_at.path(name), 'w+')
                procs[name] = start_node(node_command(module, params), env, logs[name])
            if on_start is not None:
                on_start(procs)
            outcome = _supervise(procs, logs, tmp, stall_timeout)
        finally:
            for name in ('analog_node', 'digital_node', 'recorder'):
                if name in procs:
                    stop_process(procs[name])
            for fh in logs.values():
                fh.flush()
            # a recorder that died leaves <out>.partial: put what it flushed in place (never
            # another run's: ours created one only if it got past its parameters, and a
            # partial still locked belongs to a live recorder)
            rec_p = procs.get('recorder')
            if rec_p is not None and rec_p.returncode != tp.EXIT_BAD_PARAM and \
                    os.path.lexists(partial_path(out)) and not partial_in_use(partial_path(out)):
                try:
                    finalize(out, force)
                except (OutputError, OSError):
                    pass
    codes = {n: p.returncode for n, p in procs.items()}
    summary = {'file': out, 'domain': lock.domain, 'wall_seconds': time.monotonic() - t_start,
               'exit_codes': codes, 'outcome': outcome['outcome'],
               'config': run.to_dict()}
    rec = _tail_json(logs['recorder'])
    if rec:
        summary['messages'] = rec.get('messages')
        summary['duplicates'] = rec.get('duplicates')
    for fh in logs.values():
        fh.close()
    if outcome['outcome'] == 'failed':
        raise RunFailed(outcome['reason'] + logs_at.note())
    if verify:
        from .analysis import timing
        from .recording import RecordingError, read_recording
        try:
            rec = read_recording(out)
        except RecordingError as e:
            raise RunIncomplete(f'run incomplete: {e}{logs_at.note()}') from None
        tm = timing(rec)
        problems = check_outcome(run, rec, tm)
        summary.update(problems=problems, timing=tm, messages=rec.counts, recording=rec)
        for st in rec.status:
            if st.get('state') == 'overload':
                summary['overload_at'] = st.get('t')
        if problems:
            summary['outcome'] = 'incomplete'
            raise RunIncomplete('run incomplete: ' + '; '.join(problems) + logs_at.note())
    return summary


def check_outcome(run, rec, tm=None):
    """What the recording of a finished run lacks (list of one-line problems; empty: complete).

    ``rec`` is a :class:`~hybrid_tools.recording.Recording` or the path of one (``tm``: its
    ``analysis.timing`` when the caller has it).  Compares the
    recording with the publishers' final counters (the plant's done/overload status, the
    computer's final report), the computer's outputs with the samples taken, and (wall clock)
    the frames the computer missed or sampled without a fresh state.
    """
    from .analysis import final_reports, timing
    from .recording import RecordingError, read_recording
    if isinstance(rec, str):
        try:
            rec = read_recording(rec)
        except RecordingError as e:
            return [str(e)]
    problems = list(rec.damage)
    plant, comp = final_reports(rec)
    if plant is None:
        problems.append('no done/overload status from the plant in the recording')
        return problems
    if comp is None:
        problems.append('no final report from the digital computer in the recording')
    checked = (tm or timing(rec))['messages']       # sequence counters against what was sent
    for topic, n in tp.sent_counts(plant, comp, run.clock).items():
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
    if run.clock == 'lockstep':
        if outs != plant.get('samples', outs):
            problems.append(f'the computer answered {outs} of {plant["samples"]} samples')
        return problems
    # wall clock: the computer's frame starts when it first sees the plant, some time into the
    # plant's run; count the frames from there (the problem time of its first sample)
    loop = run.loop
    t_end = min(plant.get('t', run.t_end), run.t_end)
    t_first = float(rec.output['t_sample'].min()) if rec.output['t_sample'].size else 0.0
    expected = int(math.floor((t_end - t_first - loop.tau) / loop.period + 1e-9)) + 1
    if outs < expected - 1:
        problems.append(f'the computer released {outs} of about {expected} outputs')
    if comp.get('missed', 0):
        problems.append(f'the computer missed {comp["missed"]} sample frames')
    if comp.get('stale', 0):
        problems.append(f'the computer sampled a stale plant state {comp["stale"]} times')
    return problems


def _tail_json(fh):
    fh.seek(0)
    last = None
    for line in fh.read().splitlines():
        line = line.strip()
        if line.startswith('{') and '"messages"' in line:
            try:
                last = json.loads(line)
            except ValueError:
                pass
    return last


def _last_error(fh):
    fh.flush()
    fh.seek(0)
    lines = [ln.strip() for ln in fh.read().splitlines() if ln.strip()]
    fh.seek(0, os.SEEK_END)
    for ln in reversed(lines):
        if 'error' in ln.lower():
            return ln
    return lines[-1] if lines else ''


class _Watch:
    """Progress of one process, from its progress file."""

    def __init__(self, path):
        self.path = path
        self.count = None
        self.changed = time.monotonic()
        self.report = None

    def poll(self, now):
        r = read_progress(self.path)
        if r is not None:
            self.report = r
            if r.get('count') != self.count:
                self.count = r.get('count')
                self.changed = now
        return now - self.changed


def _supervise(procs, logs, tmp, stall_timeout):
    watches = {name: _Watch(os.path.join(tmp, node + '.json')) for name, _, node in NODES}
    plant = procs['analog_node']
    while True:
        now = time.monotonic()
        for name, p in procs.items():
            code = p.poll()
            if code is None:
                continue
            if name == 'analog_node' and code in (tp.EXIT_DONE, tp.EXIT_OVERLOAD):
                continue
            if name == 'recorder' and code == tp.EXIT_DONE:  # it closes itself at the end
                continue
            why = _last_error(logs[name])
            how = describe_exit(code) + (' before the run finished'
                                         if code in (tp.EXIT_DONE, tp.EXIT_SIGNAL) else '')
            return {'outcome': 'failed', 'reason': f'{name} {how}' + (f': {why}' if why else '')}
        if plant.poll() in (tp.EXIT_DONE, tp.EXIT_OVERLOAD):
            break
        stalled = {n: w.poll(now) for n, w in watches.items() if procs[n].poll() is None}
        if any(v > stall_timeout for v in stalled.values()):
            return {'outcome': 'failed',
                    'reason': _stall_reason(procs, watches, stalled, stall_timeout)}
        time.sleep(0.05)
    outcome = 'overload' if plant.returncode == tp.EXIT_OVERLOAD else 'done'
    # the recorder closes the file itself once it has every message of the run
    rec = procs['recorder']
    end = time.monotonic() + 15.0
    while rec.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    if rec.poll() is None:
        stop_process(rec)
    if rec.returncode != tp.EXIT_DONE:
        return {'outcome': 'failed', 'reason': f'recorder {describe_exit(rec.returncode)}: '
                                               f'{_last_error(logs["recorder"])}'}
    return {'outcome': outcome}


def _stall_reason(procs, watches, stalled, limit):
    stopped = [n for n in procs if process_state(procs[n].pid) == 'T']
    waiting = (watches['analog_node'].report or {}).get('waiting')
    if stopped:
        who = stopped[0]
        how = 'is stopped (SIGSTOP or a debugger)'
    else:
        # the plant says whom it waits for (by ROS node name); else the longest stalled
        who = next((proc for proc, _, node in NODES if waiting and waiting.startswith(node)),
                   max(stalled, key=stalled.get))
        how = 'runs but reports no progress'
    detail = f'; the plant is waiting for {waiting}' if waiting else ''
    return (f'{who} made no progress for {stalled.get(who, limit):.0f} s ({how}){detail}; '
            f'stall limit {limit:g} s')
