"""
Campaigns: distributed runs over a grid of samples per cycle, several at once.

Each run takes its own ROS domain (:class:`~hybrid_tools.processes.DomainLock`) and is analysed
from its recording; the measured stability limit is the boundary between the runs found
unstable and stable, set against the exact model's.  Locally the points run on reused loop
processes (:class:`~hybrid_tools.pool.LoopPool`, one pool per point running at once: the
processes start once per sweep, not once per point) unless ``reuse=False``; a point that goes
wrong replaces its pool's processes, so the next point starts clean.  With a Dask scheduler
the points run on the cluster's workers instead (:func:`cluster_point`: each worker thread
runs the loop processes, reused the same way, on a ROS domain of its own host, analyses the
recording there and sends back the result and, if asked, the recording's bytes).
"""

import atexit
from concurrent.futures import as_completed, ThreadPoolExecutor
import contextlib
import dataclasses
import os
import signal
import sys
import threading
import time

from compensators import ConfigError, RunConfig, stability_limit
from hybrid_common import topics as tp
from hybrid_common.files import OutputError, partial_in_use, partial_path, write_result

from .analysis import analyze, is_verdict
from .errors import ToolError
from .launch import run_loop
from .meter import Meter
from .pool import LoopPool
from .processes import private_folder
from .recording import read_recording
from .supervise import STALL_TIMEOUT

__all__ = ['bracket_path', 'bracketed', 'CampaignInterrupted', 'cluster_point', 'failure_summary',
           'interpolated_limit', 'measure_atlas', 'measured_limit', 'point_path', 'run_points',
           'run_sweep', 'sweep_runs', 'sweep_table']


def point_path(out_dir, n):
    """
    Return the recording path of the sweep point at ``n`` samples per cycle.

    The name is ``n`` itself, at least three decimals and as many as it takes to be exact
    (``n0010.000``, ``n0010.0004``), so two distinct points never share a file.
    """
    whole, _, frac = repr(float(n)).partition('.')
    if not whole.isdigit() or not frac.isdigit():          # repr with an exponent
        raise ValueError(f'a sweep point of {n!r} samples per cycle has no file name')
    return os.path.join(out_dir, f'n{int(whole):04d}.{frac.ljust(3, "0")}.mcap')


def _one(run, path, force, stall_timeout, slot, on_start=None, detail=False):
    """
    Run one point and analyse it: its result dict (:class:`ToolError` if it failed).

    ``detail``: the run's whole summary (``summary``, its recording included) and analysis
    (``analysis``) are in the result too, and an analysis without a verdict is returned, not
    raised (a scenario summarises every run it made).

    ``slot`` is a context manager that gives the loop processes to run on (a
    :class:`LoopPool`, or None for fresh ones) and holds one of the campaign's run slots;
    the run holds it, the analysis after it does not, so the next point's run starts while
    this one is analysed.  ``on_start`` is called with the run's processes once they are
    started.
    """
    with slot as pool:
        s = run_loop(run, path, force=force, stall_timeout=stall_timeout, pool=pool,
                     on_start=on_start)
    a = analyze(s['recording'])
    if detail:
        return {'file': path, 'summary': s, 'analysis': a}
    return _row(run, path, s['outcome'], s['wall_seconds'], a)


def _row(run, path, outcome, wall_seconds, a):
    """Return a point's result dict from its analysis (:class:`ToolError` if no verdict)."""
    if not is_verdict(a['verdict']):
        raise ToolError(f'analysis: {a["verdict"]}: ' + '; '.join(a['mismatch'] + a['incomplete']))
    return {'n': run.loop.samples_per_cycle, 'file': path, 'outcome': outcome,
            'wall_seconds': wall_seconds, 'stable': a['stable'], 'verdict': a['verdict'],
            'identified_radius': a['identified']['spectral_radius'],
            'analytic_radius': a['analytic']['spectral_radius'],
            'analytic_stable': a['analytic']['stable'],
            'dominant': a.get('dominant'), 'identified_s': a['identified']['s'],
            'analytic_s': a['analytic']['s'], 'criteria': a.get('criteria')}


class _NotStarted(Exception):
    """A point whose slot came after the campaign was stopped: it never ran."""


class _Slots:
    """
    At most ``jobs`` runs at once, each on a pool of loop processes kept for the next run.

    ``take(run)`` is the context manager :func:`_one` runs in: it waits for a free slot and
    gives the slot's :class:`LoopPool` (made on first use; None for fresh processes, and for
    runs across network namespaces, which always start their own).  A pool frees its slot as
    soon as its processes are done with the run (:attr:`LoopPool.on_free`), so the next run
    starts while this one's recording is still being read and checked.  Once ``stop`` (an
    object with ``is_set()``; default: never) is set no slot is given: a point waiting for
    one, or given one after the stop, raises :class:`_NotStarted` and never starts.
    """

    def __init__(self, jobs, reuse, stop=None):
        self.free = threading.BoundedSemaphore(jobs)
        self.reuse, self.stop = reuse, stop if stop is not None else threading.Event()
        self.lock = threading.Lock()
        self.idle, self.made = [], []

    @contextlib.contextmanager
    def take(self, run):
        while not self.free.acquire(timeout=0.05):
            if self.stop.is_set():
                raise _NotStarted
        if self.stop.is_set():            # the slot came after the stop: do not start
            self.free.release()
            raise _NotStarted
        pool, freed = None, False

        def give_back():                  # once: on_free, else at the end of the block
            nonlocal freed
            with self.lock:
                if freed:
                    return
                freed = True
                if pool is not None:
                    pool.on_free = None
                    self.idle.append(pool)
            self.free.release()
        try:
            if self.reuse and run.hosts != 'netns':
                with self.lock:
                    pool = self.idle.pop() if self.idle else None
                if pool is None:
                    pool = LoopPool()
                    with self.lock:
                        self.made.append(pool)
                pool.on_free = give_back
            yield pool
        finally:
            give_back()

    def close(self):
        for pool in self.made:
            pool.close()


_WORKER = threading.local()


def _worker_pool():
    """Return the loop processes of this worker thread (kept for its later points)."""
    pool = getattr(_WORKER, 'pool', None)
    if pool is None:
        pool = _WORKER.pool = LoopPool()
        atexit.register(pool.close)
    return pool


def cluster_point(run_dict, stall_timeout, want_recording, reuse=True, keep_as='sweep'):
    """
    Run one sweep point on a Dask worker: ``(result, recording bytes or None, worker)``.

    With ``want_recording`` the recording comes back as bytes and its folder on the worker is
    removed; without it (``--no-fetch``) the recording stays on the worker's host, in
    :func:`kept_folder` ``(keep_as)``, and ``file`` is its path there.  A point that fails
    keeps its folder (recording so far and node logs) and says where, on which host.  With
    ``reuse`` the point runs on the loop processes this worker thread keeps from point to point.
    """
    import shutil
    import socket
    host = socket.gethostname()
    run = RunConfig.from_dict(run_dict)
    where = private_folder('point') if want_recording else kept_folder(keep_as)
    done = False
    try:
        path = point_path(where, run.loop.samples_per_cycle)
        pool = _worker_pool() if reuse and run.hosts != 'netns' else None
        try:
            res = _one(run, path, False, stall_timeout, contextlib.nullcontext(pool))
        except ToolError as e:
            raise ToolError(f'on {host}: {e} (kept in {where})') from None
        data = None
        if want_recording:
            with open(path, 'rb') as fh:
                data = fh.read()
        done = True
        return res, data, host
    finally:
        if want_recording and done:
            shutil.rmtree(where, ignore_errors=True)


def _kept_name(paths):
    """Name the folder a worker keeps this campaign's recordings in: OUT, date, client pid."""
    out = os.path.dirname(os.path.dirname(os.path.abspath(paths[0]))) if paths else 'sweep'
    return f'{os.path.basename(out)}-{time.strftime("%Y%m%d-%H%M%S")}-{os.getpid()}'


#: where a worker keeps the recordings it does not send back (``HYBRID_CLUSTER_RUNS``)
KEPT_ENV = 'HYBRID_CLUSTER_RUNS'


def kept_folder(name):
    """
    Return (made) the folder ``name`` under the worker's folder of kept recordings.

    ``$HYBRID_CLUSTER_RUNS``, else ``~/hybrid-cluster-runs``: a folder of the user's, never
    swept as temporary.
    """
    base = os.environ.get(KEPT_ENV) or os.path.join(os.path.expanduser('~'),
                                                    'hybrid-cluster-runs')
    path = os.path.join(base, os.path.basename(name))
    os.makedirs(path, exist_ok=True)
    return path


#: seconds a cluster sweep waits with no worker at all before its remaining points fail
LOST_WORKERS_TIMEOUT = 30.0


def _workers(client):
    """Return how many workers the scheduler has (0 if it cannot say)."""
    try:
        return len(client.scheduler_info().get('workers', {}))
    except Exception:            # the scheduler itself gone: no worker either
        return 0


def _fetched(future, path, force):
    """Return a cluster point's result, its recording stored at ``path`` when fetched."""
    from distributed import KilledWorker
    try:
        res, data, host = future.result()
    except KilledWorker:
        raise ToolError('its Dask worker died while running it, more than once') from None
    if data is not None:
        _write_recording(path, data, force)
        res['file'] = path
    else:
        res['file'] = f'{host}:{res["file"]}'
    return dict(res, worker=host)


def _connect(scheduler):
    try:
        from distributed import Client
    except ImportError:
        raise ToolError('--scheduler needs the dask distributed package (scripts/setup '
                        'installs it)') from None
    try:
        return Client(scheduler, timeout=20)
    except Exception as e:      # refused, timed out, or something else answering there
        raise ToolError(f'cannot reach the Dask scheduler at {scheduler}: {type(e).__name__}: '
                        f'{" ".join(str(e).split())[:200]}') from None


def _write_recording(path, data, force):
    """Store a point's recording fetched from a worker (never over a file without force)."""
    try:
        write_result(path, lambda fh: fh.write(data), force)
    except OutputError as e:
        raise ToolError(str(e)) from None


def sweep_runs(base: RunConfig, grid):
    """
    Return the run of every point of ``grid`` (samples per cycle), each built and checked.

    A point the loop cannot run at (an excitation above its Nyquist frequency, a delay
    schedule too steep for its period, ...) raises :class:`~compensators.ConfigError` naming
    the point, before any point starts.
    """
    runs = []
    for n in grid:
        try:
            runs.append(dataclasses.replace(base, loop=base.loop.with_samples_per_cycle(n)))
        except ConfigError as e:
            raise ConfigError(f'sweep point at {n:g} samples per cycle: {e}') from None
    return runs


def run_sweep(base: RunConfig, grid, out_dir, jobs=None, progress=True, force=False,
              stall_timeout=STALL_TIMEOUT, scheduler=None, fetch=True, reuse=True):
    """
    Run the distributed loop at every samples-per-cycle value of ``grid``.

    A point whose run or analysis fails is reported in its result (``error``) and the sweep
    goes on; the caller decides what a failed point means.  ``scheduler`` (a Dask
    scheduler's address) runs the points on that cluster's workers; ``fetch`` then copies
    each point's recording back into ``out_dir`` (else ``file`` names the worker's host).
    ``reuse``: run on reused loop processes (False: new processes for every point).
    Returns ``(results, seconds)`` (see :func:`run_points`).
    """
    runs = sweep_runs(base, grid)
    paths = [point_path(out_dir, r.loop.samples_per_cycle) for r in runs]
    return run_points(runs, paths, jobs, progress, force, stall_timeout, scheduler, fetch,
                      reuse)


def run_points(runs, paths, jobs=None, progress=True, force=False, stall_timeout=STALL_TIMEOUT,
               scheduler=None, fetch=True, reuse=True, label='sweep', detail=False,
               stop_on_error=False):
    """
    Run and analyse each of ``runs``, recording run i to ``paths[i]``, several at once.

    Returns ``(results, seconds)``: per run the analysis' result dict (or ``error`` and
    ``stable: None``), in the order of ``runs``.  The other arguments as :func:`run_sweep`;
    ``detail`` as :func:`_one` (on this host only); ``stop_on_error``: no point starts
    after one failed (those not started stay None), on this host.

    The first SIGINT or SIGTERM (from the main thread's point of view) stops the campaign:
    no new point starts (not even one whose slot frees after it), the running ones end (a
    terminal's Ctrl-C reaches their node processes too, which end their runs), a recording
    that is not complete is removed, and :class:`CampaignInterrupted` carries the results of
    the points that finished.  A second SIGINT ends the running points at once (their
    processes terminated, then killed), joins the campaign's threads and raises the same
    :class:`CampaignInterrupted` after the same clean-up, so the caller still lists every
    point that finished; further signals are ignored while that bounded clean-up runs.
    """
    for d in {os.path.dirname(p) for p in paths}:
        os.makedirs(d, exist_ok=True)
    jobs = jobs or max(1, min(len(runs), (os.cpu_count() or 2)))
    results = [None] * len(runs)
    existed = [os.path.lexists(p) for p in paths]
    t0 = time.monotonic()
    meter = Meter(label, len(runs), enabled=progress)
    stop = _StopOnSignal(label)
    halt = threading.Event()          # a point failed and stop_on_error: start no other

    def settle(i, get):
        try:
            results[i] = get()
        except ToolError as e:
            results[i] = {'n': runs[i].loop.samples_per_cycle, 'error': str(e), 'stable': None}
        except Exception as e:    # one point's defect must not lose the others
            results[i] = {'n': runs[i].loop.samples_per_cycle, 'stable': None,
                          'error': f'internal error: {type(e).__name__}: {e}'}
        if stop_on_error and results[i].get('error'):
            halt.set()

    clean = False
    with stop:                     # held through the clean-up: a third Ctrl-C cannot cut it
        try:
            if scheduler is not None:
                _on_cluster(runs, paths, results, settle, meter, stop, scheduler, stall_timeout,
                            fetch, reuse, force, t0)
            else:
                _on_this_host(runs, paths, settle, meter, _AnyOf(stop, halt), jobs, reuse,
                              force, stall_timeout, detail)
            clean = True
        except KeyboardInterrupt:
            if not stop.is_set():
                raise
            # the second Ctrl-C: the running points were ended; what finished is kept below
        finally:
            meter.close()
            if stop.is_set() or not clean:
                _remove_unfinished(paths, results, existed, runs, detail)
    secs = time.monotonic() - t0
    if stop.is_set():
        raise CampaignInterrupted(results, secs, stop.why)
    return results, secs


class CampaignInterrupted(KeyboardInterrupt):
    """A campaign stopped by a signal: ``results`` (None for points not run), ``seconds``."""

    def __init__(self, results, seconds, why):
        super().__init__(why)
        self.results, self.seconds, self.why = results, seconds, why


class _StopOnSignal:
    """
    The first SIGINT or SIGTERM sets the flag (and says so); a second SIGINT interrupts.

    Installed only in the main thread (signal handlers live there); elsewhere the flag is
    never set and the signals keep their handlers.
    """

    def __init__(self, label):
        self.label, self.why, self._event = label, '', threading.Event()
        self._old = {}
        self.at_once = False

    def is_set(self):
        return self._event.is_set()

    def _handler(self, signum, frame):
        if self._event.is_set():
            if signum == signal.SIGINT and not self.at_once:
                self.at_once = True
                raise KeyboardInterrupt
            return
        self.why = signal.Signals(signum).name
        self._event.set()
        sys.stderr.write(f'\nhybrid: {self.why}: no new {self.label} point starts; the running '
                         'ones end, then the table of those that finished is written '
                         '(Ctrl-C again: at once)\n')
        sys.stderr.flush()

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


def _remove_unfinished(paths, results, existed, runs, detail=False):
    """
    Remove what this campaign's unfinished points left under their final names.

    A point whose run did not end with a result (interrupted, failed by the interruption) has
    no row that vouches for its file.  A recording that is complete on its own (read whole,
    the plant's end and the computer's final report in it) is kept and given its row from
    its analysis: the signal came while its processes were ending (a scenario's complete
    recordings were removed so, 3 times of 3).  Anything else goes; files that were there
    before the campaign (``existed``) are never touched.
    """
    deadline = time.monotonic() + 10.0           # an interrupted recorder is still finishing
    for i, path in enumerate(paths):
        if existed[i] or (results[i] is not None and not results[i].get('error')):
            continue
        while os.path.lexists(partial_path(path)) and partial_in_use(partial_path(path)) \
                and time.monotonic() < deadline:
            time.sleep(0.1)
        kept = _complete_row(runs[i], path, detail)
        if kept is not None:
            results[i] = kept
            continue
        for leftover in (path, partial_path(path)):
            if os.path.lexists(leftover) and not partial_in_use(leftover):
                try:
                    os.unlink(leftover)
                except OSError:
                    pass


def _complete_row(run, path, detail):
    """Return the row of a recording complete on its own at ``path`` (None: it is not)."""
    if not os.path.isfile(path) or os.path.islink(path):
        return None
    try:
        rec = read_recording(path)
    except Exception:                  # damaged, short, not a recording: not complete
        return None
    if rec.truncated or not any(tp.is_plant_final(st) for st in rec.status) or \
            not any(tp.is_computer_final(st) for st in rec.status):
        return None
    plant = next(st for st in reversed(rec.status) if tp.is_plant_final(st))
    try:
        a = analyze(rec)
        if detail:
            return {'file': path, 'analysis': a, 'kept': True}
        return dict(_row(run, path, plant['state'], None, a), kept=True)
    except Exception as e:             # kept, but its analysis says why it has no verdict
        return {'n': run.loop.samples_per_cycle, 'file': path, 'stable': None, 'kept': True,
                'error': f'interrupted; its complete recording is kept: {e}'}


class _AnyOf:
    """Set when any of the flags is (``is_set()``): a signal or a failed point."""

    def __init__(self, *flags):
        self.flags = flags

    def is_set(self):
        return any(f.is_set() for f in self.flags)


class _Running:
    """
    The node processes of the points running now, by point.

    A point whose processes start after the stop (it took its slot just before) is ended the
    way a terminal's Ctrl-C ends the others (SIGINT to each process); :meth:`abort` ends every
    running point at once (the second Ctrl-C).
    """

    def __init__(self, stop):
        self.stop, self.lock, self.procs = stop, threading.Lock(), {}

    def add(self, i, procs):
        with self.lock:
            self.procs[i] = procs
        if self.stop.is_set():
            _signal(list(procs.values()), signal.SIGINT)

    def remove(self, i):
        with self.lock:
            self.procs.pop(i, None)

    def abort(self, grace=2.0):
        """Terminate every running point's processes, then kill those still there."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            with self.lock:
                live = [p for procs in self.procs.values() for p in procs.values()]
            _signal(live, sig)
            end = time.monotonic() + grace
            while any(p.poll() is None for p in live) and time.monotonic() < end:
                time.sleep(0.05)


def _signal(procs, sig):
    for p in procs:
        try:
            if p.poll() is None:
                p.send_signal(sig)
        except OSError:                  # gone in between
            pass


def _on_this_host(runs, paths, settle, meter, stop, jobs, reuse, force, stall_timeout,
                  detail=False):
    """
    Run the points here: at most ``jobs`` runs at once, none started after ``stop``.

    Every thread is joined before this returns, whatever the way out; on the second Ctrl-C
    (KeyboardInterrupt) the running points are ended first and the points that finished
    meanwhile are settled too.
    """
    slots = _Slots(jobs, reuse, stop)
    running = _Running(stop)

    def job(i):
        try:
            return _one(runs[i], paths[i], force, stall_timeout, slots.take(runs[i]),
                        on_start=lambda procs: running.add(i, procs), detail=detail)
        except _NotStarted:
            return None
        finally:
            running.remove(i)

    def collect(f):
        seen.add(f)
        if f.exception() is None and f.result() is None:
            return                                        # never started: not in the table
        settle(futs[f], f.result)
        meter.step()
    # twice the runs at once in threads: a point's analysis overlaps the next runs
    ex = ThreadPoolExecutor(max_workers=2 * jobs)
    futs, seen = {}, set()
    try:
        for i in range(len(runs)):
            futs[ex.submit(job, i)] = i
        for f in as_completed(futs):
            collect(f)
    except KeyboardInterrupt:                             # the second Ctrl-C: end them now
        running.abort()
        ex.shutdown(wait=True, cancel_futures=True)
        for f in futs:
            if f.done() and not f.cancelled() and f not in seen:
                collect(f)
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)       # no thread outlives the campaign
        slots.close()


def _on_cluster(runs, paths, results, settle, meter, stop, scheduler, stall_timeout, fetch,
                reuse, force, t0):
    """Run the points on a Dask cluster; a stop cancels the points not finished."""
    from distributed import wait as dask_wait
    client = _connect(scheduler)
    try:
        keep_as = _kept_name(paths)
        futs = {client.submit(cluster_point, r.to_dict(), stall_timeout, fetch, reuse,
                              keep_as, pure=False,
                              key=f'hybrid-point-{i}-{os.getpid()}-{t0}'): i
                for i, r in enumerate(runs)}
        pending, alone_since = set(futs), None
        while pending:
            if stop.is_set():
                for f in pending:
                    f.cancel()
                break
            try:
                done, pending = dask_wait(pending, timeout=1.0, return_when='FIRST_COMPLETED')
            except TimeoutError:                      # nothing finished in that second
                done = set()
            for f in done:
                i = futs[f]

                def get(f=f, i=i):
                    return _fetched(f, paths[i], force)
                settle(i, get)
                meter.step()
            if done or not pending:
                continue
            # nothing finished this second: a cluster without workers never will
            if _workers(client):
                alone_since = None
                continue
            alone_since = alone_since or time.monotonic()
            if time.monotonic() - alone_since > LOST_WORKERS_TIMEOUT:
                for f in pending:
                    i = futs[f]
                    results[i] = {'n': runs[i].loop.samples_per_cycle, 'stable': None,
                                  'error': f'not run: the cluster at {scheduler} has had no '
                                           f'worker for {LOST_WORKERS_TIMEOUT:g} s (lost '
                                           'or never started)'}
                    f.cancel()
                    meter.step()
                pending = set()
    finally:
        client.close()


def measured_limit(results):
    """Boundary between the highest unstable and the lowest stable rate above it."""
    ok = sorted((r for r in results if r.get('stable') is not None), key=lambda r: r['n'])
    unstable = [r['n'] for r in ok if not r['stable']]
    if not unstable:
        return None
    top = max(unstable)
    above = [r['n'] for r in ok if r['n'] > top and r['stable']]
    if not above:
        return None
    return 0.5 * (top + min(above))


def interpolated_limit(results):
    """Where the identified largest |z| crosses 1 between the two bracketing runs (linear)."""
    mid = measured_limit(results)
    if mid is None:
        return None
    ok = sorted((r for r in results if r.get('stable') is not None), key=lambda r: r['n'])
    top = max(r['n'] for r in ok if not r['stable'])
    lo = next(r for r in ok if r['n'] == top)
    hi = min((r for r in ok if r['n'] > top and r['stable']), key=lambda r: r['n'])
    a, b = lo['identified_radius'], hi['identified_radius']
    if not (a >= 1.0 > b):
        return mid
    return lo['n'] + (a - 1.0) / (a - b) * (hi['n'] - lo['n'])


def _cell(text, width=160):
    """Return ``text`` as one table cell: one line, no pipe, at most ``width`` characters."""
    text = ' '.join(str(text).split()).replace('|', '/')
    return text if len(text) <= width else text[:width - 3] + '...'


def failure_summary(results, what='the sweep'):
    """
    Return the one line that ends a campaign whose points failed, or ``None``.

    It counts the failed points and names each distinct reason once (with how many points it
    stopped), so a sweep that failed everywhere for one cause says that cause.
    """
    reasons = {}
    for r in results:
        if r.get('error'):
            why = _cell(r['error'])
            reasons[why] = reasons.get(why, 0) + 1
    if not reasons:
        return None
    n = sum(reasons.values())
    told = '; '.join(why if k == 1 else f'{why} ({k} points)' for why, k in reasons.items())
    return f'{n} run(s) of {what} failed: {told}'


def sweep_table(base, results):
    """
    Markdown table of a sweep, with the measured and analytic limits.

    Returns ``(markdown, measured_limit, analytic_limit)``.
    """
    lim = stability_limit(base.loop)
    meas = measured_limit(results)
    lines = [f'Sweep: {base.loop.compensator.spec}, {base.loop.plant_text}, tau/T = '
             f'{base.loop.tau_over_t:g}, clock {base.clock}', '',
             '| samples/cycle | measured | analytic | identified max abs z | analytic max abs z '
             '| dominant root rel. error |',
             '|---:|---|---|---:|---:|---:|']
    for r in sorted(results, key=lambda r: r['n']):
        if r.get('error'):
            why = _cell(r['error'])
            lines.append(f"| {r['n']:.2f} | run failed: {why} | | | | |")
            continue
        dom = r.get('dominant') or {}
        lines.append(f"| {r['n']:.2f} | {'stable' if r['stable'] else 'UNSTABLE'} | "
                     f"{'stable' if r['analytic_stable'] else 'UNSTABLE'} | "
                     f"{r['identified_radius']:.6f} | "
                     f"{r['analytic_radius']:.6f} | {dom.get('relative', float('nan')):.2e} |")
    al = lim.samples_per_cycle
    lines += ['', f'analytic stability limit: {al:.2f} samples/cycle' if al else
              'analytic: no stability limit in 2..1000',
              f'measured stability limit: {meas:.2f} samples/cycle (midpoint of the bracketing '
              'runs), '
              f'{interpolated_limit(results):.2f} (identified |z| = 1, interpolated between them)'
              if meas else 'measured: no boundary inside the grid']
    return '\n'.join(lines), meas, al


#: the two runs that bracket an atlas point's limit
BRACKET = (('below', -1.0), ('above', 1.0))


def bracketed(points):
    """Return the indices of the atlas points that have a limit to bracket."""
    return [k for k, p in enumerate(points) if not p.error and p.limit is not None]


def bracket_path(out_dir, k, side):
    """Return the recording path of atlas point ``k``'s run on ``side`` of its limit."""
    return os.path.join(out_dir, f'point{k:05d}-{side}.mcap')


def measure_atlas(loop, points, out_dir, margin=0.1, cycles=12.0, fine_steps=50, **kw):
    """
    Measure the atlas's column of runs: each point's limit bracketed by two lockstep runs.

    For every point with a limit (samples per cycle of its own natural frequency), the loop of
    the point runs at ``(1 - margin)`` and ``(1 + margin)`` times it, each recording analysed
    like a sweep point (recordings in ``out_dir``, named by point index and side).  The run
    below must come out unstable and the one above stable for the measurement to agree with
    the exact limit.  ``kw`` goes to :func:`run_points` (jobs, scheduler, reuse, ...).

    Returns ``(measured, seconds)``: per point None (no limit to bracket) or a dict with
    ``below`` and ``above`` (``n``, ``stable``, ``identified_radius``, ``analytic_radius``,
    ``file``, ``error``) and ``agrees`` (True, False, or None when a run failed).
    """
    from compensators.atlas import point_loop
    runs, paths, owner = [], [], []
    for k in bracketed(points):
        p = points[k]
        cfg = point_loop(loop, p.param, p.value, p.tau_over_t, p.compensator)
        for side, sign in BRACKET:
            n = p.limit * (1.0 + sign * margin)
            runs.append(RunConfig(loop=cfg.with_samples_per_cycle(n), clock='lockstep',
                                  cycles=cycles, fine_steps=fine_steps))
            paths.append(bracket_path(out_dir, k, side))
            owner.append((k, side))
    results, secs = run_points(runs, paths, label='atlas runs', **kw) if runs else ([], 0.0)
    measured = [None] * len(points)
    keep = ('n', 'stable', 'identified_radius', 'analytic_radius', 'file', 'error')
    for (k, side), r in zip(owner, results):
        measured[k] = measured[k] or {}
        measured[k][side] = {key: r.get(key) for key in keep}
    for m in measured:
        if m is not None:
            lo, hi = m['below']['stable'], m['above']['stable']
            m['agrees'] = None if lo is None or hi is None else (lo is False and hi is True)
    return measured, secs
