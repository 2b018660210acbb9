"""
A node process that takes one run after another (the loop processes a sweep reuses).

``python -m hybrid_common.serve MODULE`` imports the node module ``MODULE`` (for example
``analog_node.analog_plant``) once and runs its ``main(args)`` for each request, every time in
a fresh rclpy context (a new DDS participant, new endpoints, nothing kept from the run
before; the threads back to ordinary scheduling after a wall-clock run made them real-time),
so a sweep pays the interpreter's start and the imports once per process instead of once per
point.  Requests are JSON lines on standard input:

``{"run": [ARGS...], "log": PATH, "result": PATH}``
    Run the node once with these ROS arguments (``--ros-args --params-file ...``), its output
    (standard output and error) going to ``log``.  When ``main`` returns, its exit status is
    written to ``result`` as ``{"exit": N}`` (written whole, then renamed into place).
``{"stop": true}``
    End the current run the way SIGINT does: its context is shut down (repeatedly, until the
    run has ended, so a stop that arrives while the node is still starting is not lost).

At the end of input the process exits.  A run that ends in an exception ``main`` does not
handle gets exit status 1 and the process exits after writing it, so a supervisor never
reuses a process whose last run went wrong in a way nobody foresaw.
"""

import importlib
import json
import os
import queue
import sys
import threading
import traceback

USAGE = 'usage: python -m hybrid_common.serve NODE_MODULE'
#: seconds between the stop's attempts to shut the run's context down
_STOP_RETRY = 0.02


def _read_requests(requests):
    for line in sys.stdin:
        line = line.strip()
        if line:
            try:
                requests.put(json.loads(line))
            except ValueError:
                requests.put({'bad': line[:80]})
    requests.put(None)


def _write_result(path, code):
    tmp = path + '.tmp'
    with open(tmp, 'w') as fh:
        json.dump({'exit': code}, fh)
    os.replace(tmp, path)


class _Run:
    """The run in progress: a stop request shuts its context down until it has ended."""

    def __init__(self):
        self.ended = threading.Event()
        self.stopper = None

    def stop(self):
        if self.stopper is None:
            self.stopper = threading.Thread(target=self._stop, daemon=True)
            self.stopper.start()

    def _stop(self):
        import rclpy
        while not self.ended.is_set():
            rclpy.try_shutdown()
            self.ended.wait(_STOP_RETRY)


def _redirect(log_path):
    """Point standard output and error (the Python objects and fds 1, 2) at ``log_path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def serve(main):
    """Run ``main(args)`` for each request on standard input (see the module text)."""
    requests = queue.Queue()
    threading.Thread(target=_read_requests, args=(requests,), daemon=True).start()
    current = None
    pending = []
    while True:
        req = pending.pop(0) if pending else requests.get()
        if req is None:
            return 0
        if 'stop' in req:
            continue                      # no run in progress: nothing to stop
        if 'run' not in req:
            print(f'serve: error: not a request: {req}', file=sys.stderr)
            continue
        _redirect(req['log'])
        current = _Run()

        def watch(run=current):
            # stop requests during the run; anything else waits for the run's end
            while not run.ended.is_set():
                try:
                    r = requests.get(timeout=0.02)
                except queue.Empty:
                    continue
                if r is not None and 'stop' in r:
                    run.stop()
                else:
                    pending.append(r)
                    if r is None:
                        run.stop()
                        return
        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        fatal = False
        try:
            code = main(['serve'] + list(req['run']))
        except SystemExit as e:
            code, fatal = (e.code if isinstance(e.code, int) else 1), True
        except Exception:          # an unforeseen defect: report it, and do not go on
            traceback.print_exc()
            code, fatal = 1, True
        finally:
            current.ended.set()
            import rclpy
            rclpy.try_shutdown()
            # a wall-clock run made the threads real-time; the next run may be a lockstep
            # one, whose loop never sleeps and must not hold a core at real-time priority
            from .ros import schedule_process
            schedule_process(getattr(os, 'SCHED_OTHER', None))
        sys.stdout.flush()
        sys.stderr.flush()
        # the result first: the watcher may still take the next request (it keeps it)
        _write_result(req['result'], int(code))
        watcher.join()
        if fatal:
            return int(code)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0].startswith('-'):
        print(USAGE, file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(argv[0])
        node_main = module.main
    except (ImportError, AttributeError) as e:
        print(f'serve: error: cannot load node module {argv[0]!r}: {e}', file=sys.stderr)
        return 2
    try:
        return serve(node_main)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
