"""`hybrid run`: plant, computer and recorder as separate processes on a private domain."""

import json
import os
import signal
import tempfile
import threading
import time

from compensators import RunConfig

from .procs import DomainLock, describe_exit, node_command, ros_env, start_node, stop_process

__all__ = ['run_loop', 'RunFailed', 'write_params']

NODES = (('recorder', 'hybrid_recorder.recorder_node'),
         ('digital_node', 'digital_node.computer_node'),
         ('analog_node', 'analog_node.plant_node'))


class RunFailed(RuntimeError):
    """A node died or timed out; the message says which and how."""


def write_params(path, run, run_id, output):
    """The one parameters file every node of the run reads (YAML, wildcard node name)."""
    d = run.to_dict()
    lines = ['/**:', '  ros__parameters:']
    for k, v in d.items():
        lines.append(f'    {k}: {json.dumps(v)}')
    lines.append(f'    run_id: {json.dumps(run_id)}')
    lines.append(f'    output: {json.dumps(output)}')
    if run.clock == 'lockstep':
        # the computer lives in problem time: its ROS clock follows the plant's /clock
        lines += ['/digital_computer:', '  ros__parameters:', '    use_sim_time: true']
    with open(path, 'w') as fh:
        fh.write('\n'.join(lines) + '\n')


def run_loop(run: RunConfig, out, timeout=None, log_dir=None, quiet=True, domain=None,
             on_start=None):
    """Run the distributed loop once and return a summary dict.

    Parameters
    ----------
    run : RunConfig
    out : str
        MCAP file to write (its directory must exist).
    timeout : float, optional
        Wall seconds before the run is declared hung (default from the run length).
    on_start : callable, optional
        Called with the dict of Popen objects once all are started (used by kill tests).

    Raises
    ------
    RunFailed
        When a node dies or the run hangs; the other nodes are stopped and the recording
        written so far is kept.
    """
    out = os.path.abspath(out)
    if timeout is None:
        wall = run.t_end / run.time_scale if run.clock == 'wall' else 0.0
        timeout = 60.0 + 2.0 * wall + 2e-3 * run.n_samples * run.fine_steps
    tmp = tempfile.mkdtemp(prefix='hybrid-run-')
    log_dir = log_dir or tmp
    run_id = os.path.basename(out)
    params = os.path.join(tmp, 'params.yaml')
    write_params(params, run, run_id, out)
    t_start = time.monotonic()
    old_term = None
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _term_as_interrupt)
    try:
        return _run(run, out, timeout, log_dir, tmp, run_id, params, t_start, domain, on_start)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


def _term_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def _run(run, out, timeout, log_dir, tmp, run_id, params, t_start, domain, on_start):
    with DomainLock(domain) as lock:
        env = ros_env(lock.domain)
        procs, logs = {}, {}
        try:
            for name, module in NODES:
                logs[name] = open(os.path.join(log_dir, f'{name}.log'), 'w+')
                procs[name] = start_node(node_command(module, params), env, logs[name])
            if on_start is not None:
                on_start(procs)
            outcome = _supervise(procs, logs, timeout)
        finally:
            for name in ('analog_node', 'digital_node', 'recorder'):
                if name in procs:
                    stop_process(procs[name])
            for fh in logs.values():
                fh.flush()
    codes = {n: p.returncode for n, p in procs.items()}
    summary = {'file': out, 'domain': lock.domain, 'wall_seconds': time.monotonic() - t_start,
               'exit_codes': codes, 'outcome': outcome['outcome'], 'logs': log_dir,
               'config': run.to_dict()}
    rec = _tail_json(logs['recorder'])
    if rec:
        summary['messages'] = rec.get('messages')
    for fh in logs.values():
        fh.close()
    if outcome['outcome'] == 'failed':
        raise RunFailed(outcome['reason'] + f' (logs in {log_dir}; recording so far: {out})')
    return summary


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


def _supervise(procs, logs, timeout):
    deadline = time.monotonic() + timeout
    plant = procs['analog_node']
    while True:
        for name, p in procs.items():
            code = p.poll()
            if code is None:
                continue
            if name == 'analog_node' and code in (0, 3):
                continue
            if name == 'recorder' and code == 0:      # it closes itself at the end of the run
                continue
            why = _last_error(logs[name])
            how = describe_exit(code) + (' before the run finished' if code in (0, 130) else '')
            return {'outcome': 'failed',
                    'reason': f'{name} {how}' + (f': {why}' if why else '')}
        if plant.poll() in (0, 3):
            break
        if time.monotonic() > deadline:
            return {'outcome': 'failed', 'reason': f'run did not finish within {timeout:.0f} s'}
        time.sleep(0.02)
    outcome = 'overload' if plant.returncode == 3 else 'done'
    # the recorder closes the file itself once it has every message of the run
    rec = procs['recorder']
    end = time.monotonic() + 10.0
    while rec.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    if rec.poll() is None:
        stop_process(rec)
    if rec.returncode not in (0,):
        return {'outcome': 'failed', 'reason': f'recorder {describe_exit(rec.returncode)}: '
                                               f'{_last_error(logs["recorder"])}'}
    return {'outcome': outcome}
