"""Starting and stopping the node processes of a run (no ROS import: plain subprocesses)."""

import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile

__all__ = ['ros_env', 'DomainLock', 'node_command', 'start_node', 'stop_process', 'describe_exit',
           'process_state']

_LOCK_DIR = os.path.join(tempfile.gettempdir(), 'hybrid-ros-domains')


class DomainLock:
    """Hold an exclusive lock on a ROS domain id for this machine (1..100).

    Parallel runs (tests, sweeps) each take their own domain, so they never cross-talk.
    """

    def __init__(self, preferred=None):
        os.makedirs(_LOCK_DIR, exist_ok=True)
        ids = list(range(1, 101))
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
            raise RuntimeError('no free ROS domain id (1..100) on this machine')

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
    """Popen a node process that dies with its parent, output to ``log``.

    The node ties itself to this process at start (``hybrid_common.ros.die_with_parent``,
    from the environment variable set here): no pre-exec hook runs in the forked child, so
    this is safe from threads (sweeps start runs from a thread pool).
    """
    from hybrid_common.topics import PARENT_ENV
    env = dict(env, **{PARENT_ENV: str(os.getpid())})
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def process_state(pid):
    """One-letter state of a process from /proc (R, S, D, T for stopped, Z), or None."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def node_command(module, params_file, extra=()):
    """Command line that runs a node module with a parameters file."""
    return [sys.executable, '-m', module, '--ros-args', '--params-file', params_file,
            *extra]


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
    if code == 130:
        return 'exit status 130 (stopped by a signal)'
    return f'exit status {code}'
