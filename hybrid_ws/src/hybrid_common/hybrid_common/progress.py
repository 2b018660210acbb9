"""
Progress reports for the supervisor's watchdog (no ROS import).

Each node rewrites a small JSON file twice a second from a thread of its own: a counter that
grows while the node makes progress, and what it is waiting for.  A stopped or hung process
stops rewriting it; a node that runs but is starved stops its counter.  ``hybrid run`` reads
these files to name the process that stopped making progress.
"""

import json
import os
import threading
import time

__all__ = ['ProgressReporter', 'read_progress']


class ProgressReporter:
    """
    Rewrite ``path`` every ``period`` s with ``{"count", "waiting", "wall"}``.

    ``source`` is a callable returning ``(count, waiting_for_text_or_None)``.
    """

    def __init__(self, path, source, period=0.5):
        self.path, self.source, self.period = path, source, period
        self._stop = threading.Event()
        self._thread = None
        if path:
            self._thread = threading.Thread(target=self._loop, name='progress', daemon=True)
            self._thread.start()

    def _loop(self):
        while not self._stop.is_set():
            self.write()
            self._stop.wait(self.period)

    def write(self):
        if not self.path:
            return
        try:
            count, waiting = self.source()
            tmp = self.path + '.tmp'
            with open(tmp, 'w') as fh:
                json.dump({'count': count, 'waiting': waiting, 'wall': time.time()}, fh)
            os.replace(tmp, self.path)
        except (OSError, ValueError, TypeError):
            pass        # the watchdog sees a stale file, which is what it should see

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.write()


def read_progress(path):
    """Return the last report in ``path`` as a dict, or None if there is none (yet)."""
    try:
        with open(path) as fh:
            d = json.load(fh)
        d['mtime'] = os.path.getmtime(path)
        return d
    except (OSError, ValueError):
        return None
