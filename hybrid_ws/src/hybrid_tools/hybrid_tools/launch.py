"""
Launching a run: its node processes on a private domain, one parameters file, one outcome.

:func:`run_loop` takes a ROS domain of its own (:mod:`.processes`), writes the parameters
file, starts the nodes (in network namespaces with ``hosts='netns'``, or on a pool's reused
processes), watches them (:mod:`.supervise`), stops them, and checks the recording
(:mod:`.outcome`).  What runs is the :class:`~compensators.RunConfig`; how it is launched is
:class:`LaunchOptions`.  No ROS import here: the nodes are plain subprocesses.
"""

import contextlib
import dataclasses
from dataclasses import dataclass
import json
import os
import shutil
import signal
import tempfile
import threading
import time

from compensators import RunConfig
from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile
from hybrid_common.files import (check_output, finalize, OutputError, partial_in_use,
                                 partial_path, write_text)
from hybrid_common.live import MAX_VIEWERS

from .analysis import timing
from .errors import RunFailed, RunIncomplete
from .faults import LinkFaultsApplied
from .netns import Netns
from .outcome import check_outcome
from .processes import (DomainLock, node_command, private_folder, ros_args, ros_env, start_node,
                        stop_process)
from .recording import read_recording, RecordingError
from .supervise import STALL_TIMEOUT, supervise, tail_report

__all__ = ['LaunchOptions', 'netns_env', 'nodes_for', 'remaps', 'run_loop', 'write_params']


def nodes_for(run):
    """
    Return the processes of ``run`` in start order.

    The guard only with a policy, the link emulator only with an added delay or jitter.
    """
    faults = run.link_faults
    emulated = faults is not None and faults.emulated
    return tuple((n, m) for n, m in tp.NODE_MODULES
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


def write_params(path, run, run_id, output, progress_dir=None, force=False, live='',
                 live_wait=0.0, live_viewers=MAX_VIEWERS):
    """Write the one parameters file every node of the run reads (YAML, wildcard node)."""
    d = run.to_dict()
    lines = ['/**:', '  ros__parameters:']
    for k, v in d.items():
        lines.append(f'    {k}: {json.dumps(v, ensure_ascii=False)}')
    lines.append(f'    run_id: {json.dumps(run_id, ensure_ascii=False)}')
    lines.append(f'    output: {json.dumps(output, ensure_ascii=False)}')
    lines.append(f'    force: {"true" if force else "false"}')
    lines.append(f'    live: {json.dumps(live, ensure_ascii=False)}')
    lines.append(f'    live_wait: {float(live_wait)!r}')
    lines.append(f'    live_viewers: {int(live_viewers)}')
    for node, _ in nodes_for(run):
        sect = []
        if progress_dir:
            where = os.path.join(progress_dir, node + '.json')
            sect.append(f'    progress_file: {json.dumps(where, ensure_ascii=False)}')
        if sect:
            lines += [f'/{node}:', '  ros__parameters:'] + sect
    write_text(path, '\n'.join(lines) + '\n', force=True)      # the caller checked ``path``


@dataclass(frozen=True)
class LaunchOptions:
    """
    How a run is launched and watched (what runs is the :class:`~compensators.RunConfig`).

    Attributes
    ----------
    domain : int, optional
        ROS domain id to run on (default: a free one, see
        :class:`~hybrid_tools.processes.DomainLock`).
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
    live : str
        ``HOST:PORT`` where the recorder serves the run's messages to Foxglove or Lichtblick
        as it records them (:mod:`hybrid_common.live`); '' for none.  Fresh processes only.
    live_wait : float
        Seconds the run waits for a live viewer to subscribe before it starts (the watchdog
        does not count it against ``stall_timeout`` while the recorder says it waits).
    live_viewers : int
        Live viewers served at once.

    """

    log_dir: str = None
    domain: int = None
    on_start: object = None
    force: bool = False
    stall_timeout: float = STALL_TIMEOUT
    verify: bool = True
    fast_repair: bool = True
    pool: object = None
    live: str = ''
    live_wait: float = 0.0
    live_viewers: int = MAX_VIEWERS


@dataclass
class _RunFiles:
    """The files of one run: the recording, the temporary folder, parameters and logs."""

    out: str
    tmp: str
    params: str
    logs: object
    t_start: float


def run_loop(run: RunConfig, out, options=None, **kw):
    """
    Run the distributed loop once and return a summary dict.

    Parameters
    ----------
    run : RunConfig
        What to run.
    out : str
        MCAP file to write.  It must not exist (unless ``force``); it appears only when the
        recorder has finished (or, if the recorder died, with what it had flushed).
    options : LaunchOptions, optional
        How to launch it; or give its fields as keywords (``force=True``, ``pool=...``).

    Raises
    ------
    OutputError
        ``out`` exists, is being written by another run, or cannot be written (nothing started).
    RunFailed
        A node died or stalled, or (:class:`RunIncomplete`) the recording or the outputs are
        short; the other nodes are stopped and the recording written so far is kept.

    """
    if options is not None and kw:
        raise TypeError('give LaunchOptions or its fields as keywords, not both')
    opts = options if options is not None else LaunchOptions(**kw)
    if run.hosts == 'netns' and opts.pool is not None:
        opts = dataclasses.replace(opts, pool=None)   # namespaces always start their own
    if opts.live and opts.pool is not None:
        opts = dataclasses.replace(opts, pool=None)   # the live server is a fresh recorder's
    out = os.path.abspath(out)
    check_output(out, opts.force)
    tmp = private_folder('run')
    files = _RunFiles(out=out, tmp=tmp, params=os.path.join(tmp, 'params.yaml'),
                      logs=_Logs(opts.log_dir or tmp, out, kept=opts.log_dir is not None),
                      t_start=time.monotonic())
    write_params(files.params, run, os.path.basename(out), out, progress_dir=tmp,
                 force=opts.force, live=opts.live, live_wait=opts.live_wait,
                 live_viewers=opts.live_viewers)
    old_term = None
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _term_as_interrupt)
    ok = False
    try:
        s = _run(run, files, opts)
        ok = True
        return s
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if not ok:
            files.logs.keep()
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


def _run(run, files, opts):
    out, tmp, params, logs_at, pool = files.out, files.tmp, files.params, files.logs, opts.pool
    with (contextlib.nullcontext(pool) if pool is not None else DomainLock(opts.domain)) as lock, \
            contextlib.ExitStack() as stack:
        env = ros_env(lock.domain)
        net = None
        if run.hosts == 'netns':
            net = stack.enter_context(Netns(lock.domain, [tp.ROLE[n] for n, _ in nodes_for(run)]))
            env = netns_env(env, tmp, opts.fast_repair)
            faults = stack.enter_context(LinkFaultsApplied(net, run.link_faults))
        elif opts.fast_repair:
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
                    cmd = net.prefix(tp.ROLE[name]) + cmd
                procs[name] = start_node(cmd, env, logs[name])
            if opts.on_start is not None:
                opts.on_start(procs)
            if net is not None:
                faults.start(tmp)
            outcome = supervise(procs, logs, tmp, opts.stall_timeout,
                                start_grace=opts.live_wait if opts.live else 0.0)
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
                    finalize(out, opts.force)
                except (OutputError, OSError):
                    pass
    codes = {n: p.returncode for n, p in procs.items()}
    summary = {'file': out, 'domain': lock.domain,
               'wall_seconds': time.monotonic() - files.t_start, 'exit_codes': codes,
               'outcome': outcome['outcome'], 'config': run.to_dict()}
    rec = tail_report(logs[tp.RECORDER])
    if rec:
        summary['messages'] = rec.get('messages')
        summary['duplicates'] = rec.get('duplicates')
        # the recorder's CPU time over the run (the plant's and the computer's are in their
        # final reports)
        summary['recorder_cpu'] = {k: rec[k] for k in ('cpu_s', 'run_wall_s', 'cpu_share')
                                   if k in rec}
        if rec.get('live'):                     # what the live viewers got and lost
            summary['live'] = rec['live']
    for fh in logs.values():
        fh.close()
    if outcome['outcome'] == 'failed':
        raise RunFailed(outcome['reason'] + logs_at.note())
    if opts.verify:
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
                if st.get('reason') == 'force_limit':        # the rig's interlock
                    summary['force_limit'] = {'force': st.get('force'),
                                              'limit': run.loop.rig.force_limit}
        if problems:
            summary['outcome'] = 'incomplete'
            raise RunIncomplete('run incomplete: ' + '; '.join(problems) + logs_at.note())
    return summary
