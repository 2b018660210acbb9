"""
Launching a run: plant, computer and recorder as separate processes on a private domain.

The supervisor takes a ROS domain id of its own (:class:`DomainLock`), starts the three
node processes with one parameters file, watches their progress (each node rewrites a
progress file; a process whose counter stops for ``stall_timeout`` seconds is named, with
what the plant was waiting for and whether the process is stopped), stops them, and then
checks the outcome against the recording (:func:`check_outcome`): every process's exit, the
computer's outputs against the samples taken, and the recording's counts against every
publisher's final counters.  A run is ``done`` (or ``overload``) only when all of it is there.
No ROS import here: the nodes are plain subprocesses.
"""

import contextlib
import fcntl
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from compensators import RunConfig
from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile
from hybrid_common.files import (check_output, finalize, OutputError, partial_in_use,
                                 partial_path, write_text)
from hybrid_common.progress import read_progress

from .analysis import final_reports, guard_final, timing
from .args import STALL_TIMEOUT
from .errors import RunFailed, RunIncomplete
from .faults import LinkFaultsApplied
from .netns import alive, Netns
from .recording import read_recording, RecordingError

__all__ = ['check_outcome', 'describe_exit', 'DomainLock', 'node_command', 'NODES', 'nodes_for',
           'private_folder', 'process_state', 'ros_args', 'ros_env', 'run_loop', 'RunFailed',
           'RunIncomplete', 'start_node', 'stop_process', 'sweep_stale_folders', 'write_params']

_LOCK_DIR = os.path.join(tempfile.gettempdir(), 'hybrid-ros-domains')
#: the temporary folders of runs, pools and cluster points: hybrid-KIND-PID-XXXXXXXX
_FOLDER = re.compile(r'hybrid-(?:run|pool|point)-(\d+)-')


def sweep_stale_folders():
    """
    Remove the temporary folders whose process is gone (killed with SIGKILL); return them.

    Every run, pool and cluster point keeps its parameters, progress files and logs in a
    folder named with its process id and removes it at the end; only a process killed with
    SIGKILL cannot, and the next one to make a folder removes it.
    """
    base, gone = tempfile.gettempdir(), []
    for name in os.listdir(base):
        m = _FOLDER.match(name)
        if m and not alive(int(m.group(1))):
            shutil.rmtree(os.path.join(base, name), ignore_errors=True)
            gone.append(name)
    return gone


def private_folder(kind):
    """Make a temporary folder for a ``run``, ``pool`` or ``point`` of this process."""
    sweep_stale_folders()
    return tempfile.mkdtemp(prefix=f'hybrid-{kind}-{os.getpid()}-')


class DomainLock:
    """
    Hold an exclusive lock on a ROS domain id for this machine (``topics.RUN_DOMAINS``).

    Parallel runs (tests, sweeps) each take their own domain, so they never cross-talk.
    """

    def __init__(self, preferred=None):
        os.makedirs(_LOCK_DIR, exist_ok=True)
        ids = list(tp.RUN_DOMAINS)
        random.shuffle(ids)
        if preferred is not None:
            ids = [int(preferred)]
        self.fh = None
        for i in ids:
            fh = open(os.path.join(_LOCK_DIR, f'{i}.lock'), 'w')
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            self.fh, self.domain = fh, i
            break
        if self.fh is None:
            if preferred is not None:
                raise RunFailed(f'ROS domain {preferred} is taken by another run on this machine')
            raise RunFailed(f'no free ROS domain id ({min(tp.RUN_DOMAINS)}..'
                            f'{max(tp.RUN_DOMAINS)}) on this machine')

    def release(self):
        if self.fh is not None:
            self.fh.close()
            self.fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def ros_env(domain):
    """Environment for a node process: private domain, discovery on localhost only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
    return env


def start_node(cmd, env, log):
    """
    Popen a node process that dies with its parent, output to ``log``.

    The node ties itself to this process at start (``hybrid_common.ros.die_with_parent``,
    from the environment variable set here): no pre-exec hook runs in the forked child, so
    this is safe from threads (sweeps start runs from a thread pool).
    """
    env = dict(env, **{tp.PARENT_ENV: str(os.getpid())})
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def process_state(pid):
    """One-letter state of a process from /proc (R, S, D, T for stopped, Z), or None."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def ros_args(params_file, extra=()):
    """Return the ROS arguments of a node of a run: its parameters file, then ``extra``."""
    return ['--ros-args', '--params-file', params_file, *extra]


def node_command(module, params_file, extra=()):
    """Command line that runs a node module with a parameters file."""
    return [sys.executable, '-m', module, *ros_args(params_file, extra)]


def stop_process(p, sig=signal.SIGINT, grace=5.0):
    """Signal a process and wait; escalate to SIGTERM then SIGKILL. Returns its exit code."""
    if p.poll() is not None:
        return p.returncode
    try:
        p.send_signal(signal.SIGCONT)      # a stopped process cannot act on the signal
    except ProcessLookupError:
        pass
    for s, wait in ((sig, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        try:
            p.send_signal(s)
        except ProcessLookupError:
            break
        try:
            return p.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    return p.wait()


def describe_exit(code):
    if code is None:
        return 'still running'
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    if code in exits.EXIT_MEANING and code != exits.EXIT_DONE:
        return f'exit status {code} ({exits.EXIT_MEANING[code]})'
    return f'exit status {code}'


#: the processes of a run, in start order: ROS node name (= executable = module name), module
NODES = ((tp.RECORDER, 'hybrid_recorder.hybrid_recorder'),
         (tp.GUARD, 'stability_guard.stability_guard'),
         (tp.LINK, 'link_emulator.link_emulator'),
         (tp.COMPUTER, 'digital_node.digital_computer'),
         (tp.PLANT, 'analog_node.analog_plant'))


def nodes_for(run):
    """
    Return the processes of ``run`` in start order.

    The guard only with a policy, the link emulator only with an added delay or jitter.
    """
    faults = run.link_faults
    emulated = faults is not None and faults.emulated
    return tuple((n, m) for n, m in NODES
                 if (n != tp.GUARD or run.guard) and (n != tp.LINK or emulated))


def remaps(run, name):
    """ROS arguments that put node ``name`` on the link emulator's delayed copies."""
    faults = run.link_faults
    if faults is None or not faults.emulated:
        return []
    out = []
    for topic, direction in tp.LINK_DIRECTION.items():
        if tp.LINK_RECEIVER[topic] == name and faults.direction in ('both', direction):
            out += ['-r', f'{topic}:={tp.LINKED[topic]}']
    return out


def write_params(path, run, run_id, output, progress_dir=None, force=False):
    """Write the one parameters file every node of the run reads (YAML, wildcard node)."""
    d = run.to_dict()
    lines = ['/**:', '  ros__parameters:']
    for k, v in d.items():
        lines.append(f'    {k}: {json.dumps(v, ensure_ascii=False)}')
    lines.append(f'    run_id: {json.dumps(run_id, ensure_ascii=False)}')
    lines.append(f'    output: {json.dumps(output, ensure_ascii=False)}')
    lines.append(f'    force: {"true" if force else "false"}')
    for node, _ in nodes_for(run):
        sect = []
        if progress_dir:
            where = os.path.join(progress_dir, node + '.json')
            sect.append(f'    progress_file: {json.dumps(where, ensure_ascii=False)}')
        if sect:
            lines += [f'/{node}:', '  ros__parameters:'] + sect
    write_text(path, '\n'.join(lines) + '\n', force=True)      # the caller checked ``path``


def run_loop(run: RunConfig, out, log_dir=None, domain=None, on_start=None, force=False,
             stall_timeout=STALL_TIMEOUT, verify=True, fast_repair=True, pool=None):
    """
    Run the distributed loop once and return a summary dict.

    Parameters
    ----------
    run : RunConfig
        What to run.
    out : str
        MCAP file to write.  It must not exist (unless ``force``); it appears only when the
        recorder has finished (or, if the recorder died, with what it had flushed).
    domain : int, optional
        ROS domain id to run on (default: a free one, see :class:`DomainLock`).
    force : bool
        Replace an existing ``out`` (never the target of a symlink).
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
    fast_repair : bool
        The Fast DDS profile of :mod:`hybrid_common.dds` (default; False: Fast DDS's own
        timers, for comparison; a pool's processes always have the profile).
    pool : LoopPool, optional
        Run on the pool's reused processes and its domain (``domain`` is then ignored) instead
        of starting new ones; runs across network namespaces always start their own.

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
    tmp = private_folder('run')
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
                 verify, fast_repair, pool if run.hosts != 'netns' else None)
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


#: host (network namespace) of each node with ``hosts='netns'``
HOST_OF = {tp.PLANT: 'plant', tp.COMPUTER: 'computer', tp.RECORDER: 'recorder',
           tp.GUARD: 'guard', tp.LINK: 'link'}


def netns_env(env, folder, fast_repair=True):
    """
    Environment for nodes on separate hosts: discovery on the subnet, DDS over UDP only.

    With ``fast_repair`` the Fast DDS profile of :mod:`hybrid_common.dds` (written into
    ``folder``) makes reliable topics repair a lost packet within milliseconds; without it,
    Fast DDS's own timers (no profile, whatever the caller's environment named).
    """
    env = dict(env)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    # same machine, so Fast DDS would otherwise take shared memory past the network
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    if fast_repair:
        env[PROFILE_ENV] = write_profile(folder)
    else:
        env.pop(PROFILE_ENV, None)
    return env


def _run(run, out, logs_at, tmp, params, t_start, domain, on_start, force, stall_timeout, verify,
         fast_repair=True, pool=None):
    with (contextlib.nullcontext(pool) if pool is not None else DomainLock(domain)) as lock, \
            contextlib.ExitStack() as stack:
        env = ros_env(lock.domain)
        net = None
        if run.hosts == 'netns':
            net = stack.enter_context(Netns(lock.domain, [HOST_OF[n] for n, _ in nodes_for(run)]))
            env = netns_env(env, tmp, fast_repair)
            faults = stack.enter_context(LinkFaultsApplied(net, run.link_faults))
        elif fast_repair:
            env[PROFILE_ENV] = write_profile(tmp)
        procs, logs = {}, {}
        try:
            for name, module in nodes_for(run):
                logs[name] = open(logs_at.path(name), 'w+')
                if pool is not None:
                    procs[name] = pool.start(name, module, ros_args(params, remaps(run, name)),
                                             logs_at.path(name), tmp)
                    continue
                cmd = node_command(module, params, remaps(run, name))
                if net is not None:
                    cmd = net.prefix(HOST_OF[name]) + cmd
                procs[name] = start_node(cmd, env, logs[name])
            if on_start is not None:
                on_start(procs)
            if net is not None:
                faults.start(tmp)
            outcome = _supervise(procs, logs, tmp, stall_timeout)
        finally:
            for name in (tp.PLANT, tp.COMPUTER, tp.LINK, tp.GUARD, tp.RECORDER):
                if name in procs:
                    stop_process(procs[name])
            if pool is not None:
                pool.finish_run(procs)
            for fh in logs.values():
                fh.flush()
            # a recorder that died leaves <out>.partial: put what it flushed in place (never
            # another run's: ours created one only if it got past its parameters, and a
            # partial still locked belongs to a live recorder)
            rec_p = procs.get(tp.RECORDER)
            if rec_p is not None and rec_p.returncode != exits.EXIT_BAD_PARAM and \
                    os.path.lexists(partial_path(out)) and not partial_in_use(partial_path(out)):
                try:
                    finalize(out, force)
                except (OutputError, OSError):
                    pass
    codes = {n: p.returncode for n, p in procs.items()}
    summary = {'file': out, 'domain': lock.domain, 'wall_seconds': time.monotonic() - t_start,
               'exit_codes': codes, 'outcome': outcome['outcome'],
               'config': run.to_dict()}
    rec = _tail_json(logs[tp.RECORDER])
    if rec:
        summary['messages'] = rec.get('messages')
        summary['duplicates'] = rec.get('duplicates')
    for fh in logs.values():
        fh.close()
    if outcome['outcome'] == 'failed':
        raise RunFailed(outcome['reason'] + logs_at.note())
    if verify:
        try:
            rec = read_recording(out)
        except RecordingError as e:
            raise RunIncomplete(f'run incomplete: {e}{logs_at.note()}') from None
        tm = timing(rec)
        effects = []
        problems = check_outcome(run, rec, tm, effects)
        summary.update(problems=problems, timing=tm, messages=rec.counts, recording=rec,
                       fault_effects=effects)
        for st in rec.status:
            if st.get('state') == 'overload':
                summary['overload_at'] = st.get('t')
        if problems:
            summary['outcome'] = 'incomplete'
            raise RunIncomplete('run incomplete: ' + '; '.join(problems) + logs_at.note())
    return summary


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
    expected = int(math.floor((t_end - t_first - loop.tau) / loop.period + 1e-9)) + 1
    timing_problems = []
    if outs < expected - 1:
        timing_problems.append(f'the computer released {outs} of about {expected} outputs')
    if comp.get('missed', 0):
        timing_problems.append(f'the computer missed {comp["missed"]} sample frames')
    if comp.get('stale', 0):
        timing_problems.append(f'the computer sampled a stale plant state {comp["stale"]} times')
    if run.link_faults is not None and effects is not None:
        effects.extend(timing_problems)
    else:
        problems.extend(timing_problems)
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
    watches = {name: _Watch(os.path.join(tmp, name + '.json')) for name in procs}
    plant = procs[tp.PLANT]
    while True:
        now = time.monotonic()
        for name, p in procs.items():
            code = p.poll()
            if code is None:
                continue
            if name == tp.PLANT and code in tp.PLANT_FINAL.values():
                continue
            if name == tp.RECORDER and code == exits.EXIT_DONE:  # it closes itself at the end
                continue
            why = _last_error(logs[name])
            how = describe_exit(code) + (' before the run finished'
                                         if code in (exits.EXIT_DONE, exits.EXIT_SIGNAL) else '')
            return {'outcome': 'failed', 'reason': f'{name} {how}' + (f': {why}' if why else '')}
        if plant.poll() in tp.PLANT_FINAL.values():
            break
        stalled = {n: w.poll(now) for n, w in watches.items() if procs[n].poll() is None}
        if any(v > stall_timeout for v in stalled.values()):
            return {'outcome': 'failed',
                    'reason': _stall_reason(procs, watches, stalled, stall_timeout)}
        time.sleep(0.02)
    outcome = {code: state for state, code in tp.PLANT_FINAL.items()}[plant.returncode]
    # the recorder closes the file itself once it has every message of the run
    rec = procs[tp.RECORDER]
    end = time.monotonic() + 15.0
    while rec.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    if rec.poll() is None:
        stop_process(rec)
    if rec.returncode != exits.EXIT_DONE:
        return {'outcome': 'failed', 'reason': f'{tp.RECORDER} {describe_exit(rec.returncode)}: '
                                               f'{_last_error(logs[tp.RECORDER])}'}
    return {'outcome': outcome}


def _stall_reason(procs, watches, stalled, limit):
    stopped = [n for n in procs if process_state(procs[n].pid) == 'T']
    waiting = (watches[tp.PLANT].report or {}).get('waiting')
    if stopped:
        who = stopped[0]
        how = 'is stopped (SIGSTOP or a debugger)'
    else:
        # the plant says whom it waits for (by ROS node name); else the longest stalled
        who = next((node for node, _ in NODES if waiting and waiting.startswith(node)),
                   max(stalled, key=stalled.get))
        how = 'runs but reports no progress'
    detail = f'; the plant is waiting for {waiting}' if waiting else ''
    return (f'{who} made no progress for {stalled.get(who, limit):.0f} s ({how}){detail}; '
            f'stall limit {limit:g} s')
