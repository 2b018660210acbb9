"""
The processes of a run: temporary folders, ROS domain locks, starting and stopping a node.

No ROS import here: a node is a plain subprocess (``python -m MODULE --ros-args ...``) that
dies with its supervisor.  A folder or a domain lock outlives only a process killed with
SIGKILL, and the next run removes what it left.
"""

import fcntl
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from hybrid_common import exits
from hybrid_common import topics as tp

from .errors import RunFailed
from .netns import alive

__all__ = ['Child', 'describe_exit', 'DomainLock', 'node_command', 'private_folder',
           'process_state', 'ros_args', 'ros_env', 'start_node', 'stop_process',
           'sweep_stale_folders']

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
    return Child(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


class Child(subprocess.Popen):
    """
    A :class:`subprocess.Popen` whose ``poll`` and ``wait`` a signal cannot leave blocked.

    Python runs a signal's handler between two bytecodes of the main thread.  ``Popen.poll``
    takes its waitpid lock with ``acquire(False)`` and releases it in a ``try`` that begins a
    few bytecodes later: a KeyboardInterrupt between the two leaves the lock held, and every
    later look at the process says it runs and every wait blocks for good (14 % of 25,622
    interrupts of a polling loop here; an interrupted run across namespaces hung one time
    in six beside two busy loops, in ``stop_process``).  Here the lock is taken by ``with``,
    which gives it back whatever is raised, and ``wait`` is a loop of polls (every 20 ms at
    most), so a signal acts between two of them.
    """

    def poll(self):
        """Return the exit code, or None while the process runs."""
        if self.returncode is None:
            with self._waitpid_lock:           # never held long: only WNOHANG looks
                if self.returncode is None:
                    try:
                        pid, sts = os.waitpid(self.pid, os.WNOHANG)
                    except ChildProcessError:  # reaped, its status lost to an interrupt
                        self.returncode = 0 if self.returncode is None else self.returncode
                    else:
                        if pid == self.pid:
                            self._handle_exitstatus(sts)
        return self.returncode

    def wait(self, timeout=None):
        """Wait for the process' end (``timeout`` s at most, then TimeoutExpired)."""
        end = None if timeout is None else time.monotonic() + timeout
        pause = 0.0005
        while True:
            code = self.poll()
            if code is not None:
                return code
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            pause = min(pause * 2, 0.02)
            time.sleep(pause if left is None else min(pause, left))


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
    """Say how a process ended, in a few words (``exit status 3 (overload)``)."""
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
