"""
The watchdog of a run: each node's exit and progress until the plant has ended the run.

Every node rewrites a progress file; a process whose counter stops for ``stall_timeout``
seconds is named, with what the plant was waiting for and whether the process is stopped.  A
node that exits before the plant's end-of-run state fails the run with its last error line.
"""

import json
import os
import time

from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.live import WAITING
from hybrid_common.progress import read_progress

from .processes import describe_exit, process_state, stop_process

__all__ = ['STALL_RANGE', 'STALL_TIMEOUT', 'supervise', 'tail_report']

#: seconds without progress after which a process of a run is declared stalled
STALL_TIMEOUT = 60.0
#: the range a user may choose for it (``--stall-timeout``)
STALL_RANGE = (1.0, 86400.0)
#: seconds the recorder has to close its file after the plant's end of the run
RECORDER_CLOSE = 15.0


def tail_report(fh):
    """Return the last JSON report line (``{... "messages" ...}``) a node printed to ``fh``."""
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


def supervise(procs, logs, tmp, stall_timeout=STALL_TIMEOUT, start_grace=0.0):
    """
    Watch a run's processes until the plant ends it; ``{'outcome': ..., 'reason': ...}``.

    ``procs``: node name -> Popen (or a pool's look-alike), ``logs``: node name -> its log
    file, ``tmp``: the folder of the progress files.  ``outcome`` is the plant's end-of-run
    state, or ``failed`` with the reason in one line.  ``start_grace``: seconds a run may
    wait for a live viewer before it starts: while the recorder says it waits for one
    (:data:`hybrid_common.live.WAITING`), for at most that long, no process counts as
    stalled, and a stall is timed from the end of the wait.
    """
    watches = {name: _Watch(os.path.join(tmp, name + '.json')) for name in procs}
    waited_from = None              # when the recorder first said it waits for a viewer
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
        if start_grace and _waits_for_viewer(watches):
            waited_from = waited_from or now
            if now - waited_from <= start_grace:
                for w in watches.values():
                    w.changed = now
                stalled = dict.fromkeys(stalled, 0.0)
        if any(v > stall_timeout for v in stalled.values()):
            return {'outcome': 'failed',
                    'reason': _stall_reason(procs, watches, stalled, stall_timeout)}
        time.sleep(0.02)
    outcome = {code: state for state, code in tp.PLANT_FINAL.items()}[plant.returncode]
    # the recorder closes the file itself once it has every message of the run
    rec = procs[tp.RECORDER]
    end = time.monotonic() + RECORDER_CLOSE
    while rec.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    if rec.poll() is None:
        stop_process(rec)
    if rec.returncode != exits.EXIT_DONE:
        return {'outcome': 'failed', 'reason': f'{tp.RECORDER} {describe_exit(rec.returncode)}: '
                                               f'{_last_error(logs[tp.RECORDER])}'}
    return {'outcome': outcome}


def _waits_for_viewer(watches):
    w = watches.get(tp.RECORDER)
    return w is not None and (w.report or {}).get('waiting') == WAITING


def _stall_reason(procs, watches, stalled, limit):
    stopped = [n for n in procs if process_state(procs[n].pid) == 'T']
    waiting = (watches[tp.PLANT].report or {}).get('waiting')
    if stopped:
        who = stopped[0]
        how = 'is stopped (SIGSTOP or a debugger)'
    else:
        # the plant says whom it waits for (by ROS node name); else the longest stalled
        who = next((node for node, _ in tp.NODE_MODULES if waiting and waiting.startswith(node)),
                   max(stalled, key=stalled.get))
        how = 'runs but reports no progress'
    detail = f'; the plant is waiting for {waiting}' if waiting else ''
    return (f'{who} made no progress for {stalled.get(who, limit):.0f} s ({how}){detail}; '
            f'stall limit {limit:g} s')
