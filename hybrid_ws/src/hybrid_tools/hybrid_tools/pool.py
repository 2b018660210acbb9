"""
Loop processes reused from one run to the next (:class:`LoopPool`).

A pool holds one ROS domain and, per node of a run, a process of
:mod:`hybrid_common.serve` that runs the node once per request in a fresh rclpy context.
:func:`hybrid_tools.launch.run_loop` with ``pool=`` runs on those processes exactly as on
fresh ones (the same parameters file, the same watchdog, the same checks of the outcome): it
sees each node's run through a :class:`ServedRun`, which behaves as the ``Popen`` of a process
that lives for one run.  After a run in which any node did not end the normal way (a failure,
a stall, a process killed or stopped, a recorder that could not finish) every process of the
pool is replaced before the next run, so no run inherits anything from one that went wrong.
Runs across network namespaces (``hosts='netns'``) always start their own processes.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile

from .processes import Child

__all__ = ['LoopPool', 'ServedRun']

#: how each node ends a run the normal way (any other ending replaces the pool's processes)
_STOPPED = {exits.EXIT_SIGNAL, exits.EXIT_DONE}
NORMAL_END = {tp.PLANT: set(tp.PLANT_FINAL.values()), tp.RECORDER: {exits.EXIT_DONE},
              tp.COMPUTER: _STOPPED, tp.GUARD: _STOPPED, tp.LINK: _STOPPED}


class ServedRun:
    """
    One node's part of one run on a reused process, seen as the ``Popen`` of that run.

    ``poll()`` gives the exit status the node's ``main`` returned (or, if the process died
    during the run, the process's own status); SIGINT asks the process to end the run the
    way SIGINT ends a fresh node; any other signal goes to the process itself, which the pool
    then replaces.  ``pid`` is the process's, so a stopped or killed process is seen as such.
    """

    def __init__(self, server, result_path, pool):
        self.server = server
        self.pid = server.pid
        self.result = result_path
        self.pool = pool
        self.returncode = None
        self.args = server.args

    def _read_result(self):
        try:
            with open(self.result) as fh:
                return int(json.load(fh)['exit'])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def poll(self):
        if self.returncode is None:
            code = self._read_result()
            if code is None and self.server.poll() is not None:
                code = self._read_result()          # written just before the process ended
                if code is None:
                    code = self.server.returncode
            self.returncode = code
        return self.returncode

    def wait(self, timeout=None):
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(0.01)
        return self.returncode

    def send_signal(self, sig):
        if self.poll() is not None:
            return
        if sig == signal.SIGINT:
            self.pool.request(self.server, {'stop': True})
            return
        if sig != signal.SIGCONT:
            self.pool.spoiled = True
        self.server.send_signal(sig)

    def terminate(self):
        self.send_signal(signal.SIGTERM)

    def kill(self):
        self.send_signal(signal.SIGKILL)


class LoopPool:
    """
    Node processes on one ROS domain, reused by the runs given ``pool=self`` one after another.

    Use as a context manager (or call :meth:`close`): the processes are stopped and the
    domain released at the end.  One run at a time per pool; a sweep running J points at once
    holds J pools.
    """

    def __init__(self):
        from .processes import DomainLock, private_folder, ros_env
        self.lock = DomainLock()
        self.domain = self.lock.domain
        self.folder = private_folder('pool')
        self.env = dict(ros_env(self.domain), **{tp.PARENT_ENV: str(os.getpid()),
                                                 PROFILE_ENV: write_profile(self.folder)})
        self.servers = {}
        self.spoiled = False
        #: called (no arguments) once a run is done with the processes (see :meth:`finish_run`)
        self.on_free = None
        #: runs taken; for each time the processes were replaced after a run went wrong, the
        #: status each node's part of that run ended with and whether its process was alive
        self.runs = 0
        self.why_replaced = []

    @property
    def replaced(self):
        """How many times the processes were replaced after a run went wrong."""
        return len(self.why_replaced)

    def server(self, name, module):
        """Return the process that serves node ``name`` (started if none is alive)."""
        p = self.servers.get(name)
        if p is not None and p.poll() is None:
            return p
        log = open(os.path.join(self.folder, f'{name}.serve.log'), 'a')
        try:
            p = Child([sys.executable, '-m', 'hybrid_common.serve', module], env=self.env,
                      stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT, text=True)
        finally:
            log.close()
        self.servers[name] = p
        return p

    def request(self, server, req):
        """Send one request line (a process that is gone cannot take it: ignored)."""
        try:
            server.stdin.write(json.dumps(req) + '\n')
            server.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass

    def start(self, name, module, args, log_path, run_dir):
        """Start node ``name``'s part of a run; returns its :class:`ServedRun`."""
        server = self.server(name, module)
        result = os.path.join(run_dir, f'{name}.exit')
        self.request(server, {'run': list(args), 'log': log_path, 'result': result})
        return ServedRun(server, result, self)

    def finish_run(self, procs):
        """
        After a run: keep the processes only if every node ended it the normal way.

        Then :attr:`on_free` is called: the processes may take the next run (the caller still
        reads and checks this run's recording).
        """
        self.runs += 1
        normal = not self.spoiled and all(
            p.poll() in NORMAL_END.get(name, _STOPPED)
            and p.server.poll() is None for name, p in procs.items())
        if not normal:
            self.why_replaced.append({name: (p.poll(), p.server.poll() is None)
                                      for name, p in procs.items()})
            self.stop_servers()
        self.spoiled = False
        if self.on_free is not None:
            self.on_free()

    def stop_servers(self):
        """Stop every process of the pool (the next run starts new ones)."""
        servers, self.servers = self.servers, {}
        for p in servers.values():
            try:
                p.stdin.close()
            except OSError:
                pass
        for p in servers.values():
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def close(self):
        """Stop the processes, release the domain, remove the pool's folder."""
        self.stop_servers()
        self.lock.release()
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
