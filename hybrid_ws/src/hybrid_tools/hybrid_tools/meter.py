"""
A progress bar on standard error for long commands (sweeps, atlases, the advisor).

It draws only when asked to and standard error is a terminal, so a log, a pipe or ``--json``
output never gets one; it rewrites one line and ends it with a newline when closed.
"""

import sys
import time

__all__ = ['Meter']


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
        if self.enabled:
            self.stream.write('\n')
            self.stream.flush()
            self.enabled = False
