"""
Progress on standard error for long commands: a bar, and a heartbeat for every command.

:class:`Meter` is a bar for commands that count (sweeps, atlases, ensembles, the advisor).
:class:`Heartbeat` is for every command (``hybrid`` runs each inside one): once the command
has written nothing for :data:`QUIET_SECONDS`, it shows what the command is doing
(:func:`status` says; the command's name otherwise) and for how long, rewritten each second
on one line, and erases that line before the command writes again.  While a bar is drawn it
redraws the bar instead, so its elapsed time moves between steps.

Both draw only when standard error is a terminal, so a log, a pipe or ``--json`` output
never gets either.
"""

import sys
import threading
import time

__all__ = ['Heartbeat', 'Meter', 'QUIET_SECONDS', 'status']

#: seconds a command may be silent on a terminal before its heartbeat shows
QUIET_SECONDS = 3.0
#: the heartbeat running (one per process), and the bar being drawn
_STATE = {'beat': None, 'meter': None}
_LOCK = threading.RLock()


def status(text):
    """Say what the command is doing now (the heartbeat shows it; nothing without one)."""
    beat = _STATE['beat']
    if beat is not None:
        beat.doing(text)


class _Watched:
    """A text stream whose writes are timed, and erase the heartbeat's line first."""

    def __init__(self, beat, stream):
        self._beat, self._stream = beat, stream

    def write(self, text):
        with _LOCK:
            if text:
                self._beat.before_output()
            return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


class Heartbeat:
    """
    Show that a silent command is working (see the module's text); a context manager.

    Parameters
    ----------
    label : str
        What runs (``hybrid scenario``): shown until :func:`status` says more.
    quiet : float
        Seconds without output before it shows.
    stream : file, optional
        Where it draws (standard error); it draws only if that is a terminal.

    """

    def __init__(self, label, quiet=QUIET_SECONDS, stream=None, every=1.0):
        self.label, self.quiet, self.every = label, float(quiet), float(every)
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, 'isatty', lambda: False)
        try:
            self.enabled = bool(isatty())
        except ValueError:                   # a closed stream
            self.enabled = False
        self.what, self.since = label, time.monotonic()
        self.last_output = time.monotonic()
        self.shown = False
        self._stop = threading.Event()
        self._thread = None
        self._saved = None

    def doing(self, text):
        """Say what the command does from now on (its time counts from here)."""
        with _LOCK:
            self.what, self.since = ' '.join(str(text).split())[:160], time.monotonic()

    def before_output(self):
        """Erase the heartbeat's line before the command writes; time the silence from now."""
        self.last_output = time.monotonic()
        if self.shown:
            self.shown = False
            self._raw.write('\r\x1b[K')

    def __enter__(self):
        if not self.enabled:
            return self
        self._raw = self.stream
        self._saved = (sys.stdout, sys.stderr)
        sys.stdout = _Watched(self, sys.stdout)
        sys.stderr = _Watched(self, sys.stderr)
        _STATE['beat'] = self
        self._thread = threading.Thread(target=self._beat, name='heartbeat', daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        if not self.enabled:
            return False
        self._stop.set()
        self._thread.join(timeout=2.0 * self.every + 1.0)
        with _LOCK:
            _STATE['beat'] = None
            if self.shown:
                self.shown = False
                self._raw.write('\r\x1b[K')
                self._raw.flush()
            sys.stdout, sys.stderr = self._saved
        return False

    def _beat(self):
        while not self._stop.wait(self.every):
            with _LOCK:
                meter = _STATE['meter']
                try:
                    if meter is not None:
                        meter.draw()             # a bar: its time moves between steps
                        continue
                    now = time.monotonic()
                    if now - self.last_output < self.quiet:
                        continue
                    line = f'{self.what} ... {now - self.since:.0f} s'
                    self._raw.write('\r\x1b[K' + line[:200])
                    self._raw.flush()
                    self.shown = True
                except (OSError, ValueError):    # the terminal went away: stop drawing
                    return


class Meter:
    """
    ``label [#####.....] done/total  seconds`` on one line of standard error.

    Parameters
    ----------
    label : str
        What is counted (``'sweep'``, ``'atlas points'``).
    total : int
        How many there are.
    enabled : bool
        False: draw nothing.  True: draw when standard error is a terminal.

    """

    WIDTH = 30

    def __init__(self, label, total, enabled=True, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.label, self.total, self.done = label, max(int(total), 0), 0
        isatty = getattr(self.stream, 'isatty', lambda: False)
        self.enabled = bool(enabled) and self.total > 0 and isatty()
        self.t0 = time.monotonic()
        self.draw()

    def draw(self):
        """Draw the bar as it stands."""
        if not self.enabled:
            return
        with _LOCK:
            _STATE['meter'] = self
            k = int(self.WIDTH * self.done / self.total)
            el = time.monotonic() - self.t0
            self.stream.write(f'\r{self.label} [{"#" * k}{"." * (self.WIDTH - k)}] '
                              f'{self.done}/{self.total} {el:5.1f} s')
            self.stream.flush()

    def step(self, n=1):
        """Count ``n`` more done and redraw."""
        self.done = min(self.total, self.done + n)
        self.draw()

    def close(self):
        """End the bar's line (nothing if it was never drawn)."""
        with _LOCK:
            if _STATE['meter'] is self:
                _STATE['meter'] = None
            if self.enabled:
                self.stream.write('\n')
                self.stream.flush()
                self.enabled = False
