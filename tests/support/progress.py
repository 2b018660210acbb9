"""
Faults injected when a run has reached a state, never at a fixed time.

A test that signals a node "4 s after the start" bets on the machine's speed: under load the
signal can come before the run has recorded anything, or after it ended.  :func:`when_recorded`
waits (a deadline loop) until the recording being written holds at least ``states`` plant
states, read from its partial file the way a reader recovers a truncated one; the returned
``on_start`` hook of :func:`hybrid_tools.launch.run_loop` then sends the signals.
"""

import os
import threading
import time

from hybrid_common import topics as tp
from hybrid_common.files import partial_path
from hybrid_tools.recording import read_recording, RecordingError

#: seconds a run may take to reach the wanted state before the test gives up
DEADLINE = 120.0


def recorded_states(path):
    """Return how many plant states the recording at ``path`` holds so far (flushed)."""
    for candidate in (partial_path(path), path):
        if os.path.exists(candidate):
            try:
                return read_recording(candidate).counts.get(tp.STATE, 0)
            except RecordingError:
                return 0
    return 0


def wait_for_states(path, states, alive=lambda: True, deadline=DEADLINE):
    """Wait until ``path`` holds ``states`` plant states; return the count, or raise."""
    end = time.monotonic() + deadline
    while True:
        n = recorded_states(path)
        if n >= states:
            return n
        if not alive():
            raise AssertionError(f'the run ended before recording {states} states ({n})')
        if time.monotonic() > end:
            raise AssertionError(f'{path}: {n} of {states} states after {deadline} s')
        time.sleep(0.05)


def when_recorded(path, states, name, signals, holder=None):
    """
    Return an ``on_start`` hook that signals process ``name`` once ``states`` are recorded.

    ``signals`` is a list of (seconds after the previous one, signal); the first delay counts
    from the moment the state was reached.  ``holder`` (a dict) gets ``reached`` (the state
    count seen), ``signalled_at`` (time.time() of the first signal) and ``error`` (why the
    state was never reached).
    """
    holder = {} if holder is None else holder

    def go(procs):
        proc = procs[name]

        def later():
            try:
                holder['reached'] = wait_for_states(path, states, lambda: proc.poll() is None)
            except AssertionError as e:
                holder['error'] = str(e)
                return
            for delay, sig in signals:
                time.sleep(delay)
                if proc.poll() is None:
                    holder.setdefault('signalled_at', time.time())
                    proc.send_signal(sig)
        threading.Thread(target=later, daemon=True).start()
    return go
