"""
A run's child processes (``hybrid_tools.processes.Child``) stay waitable whatever a signal cuts.

Provenance: a fresh-clone suite hung in ``test_hosts.py::test_a_stopped_or_killed_run_leaves_
no_namespace[SIGINT]``: the leader's ``stop_process`` blocked for good on the waitpid lock of a
node already dead (a zombie), which a KeyboardInterrupt inside ``Popen.poll`` had left held.
The same harness as below leaked the lock of a plain ``subprocess.Popen`` in 3,325 of 25,854
interrupts (2026-12-22, Python 3.11.7).
"""

import random
import signal
import subprocess
import time

from hybrid_tools.processes import Child, stop_process
import pytest


def _interrupt_polls(p, seconds):
    """Interrupt ``p.poll()`` at random instants for ``seconds``; (interrupts, locks left)."""
    old = signal.signal(signal.SIGALRM, signal.default_int_handler)
    n = leaked = 0
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            try:
                signal.setitimer(signal.ITIMER_REAL, random.uniform(1e-5, 2e-4))
                while True:
                    p.poll()
            except KeyboardInterrupt:
                n += 1
                if p._waitpid_lock.locked():
                    leaked += 1
                    p._waitpid_lock.release()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return n, leaked


def test_an_interrupt_inside_poll_never_leaves_the_process_unwaitable(spawn):
    p = Child(['sleep', '100'])
    try:
        n, leaked = _interrupt_polls(p, 2.0)
        # enough interrupts that the plain Popen's rate (13 %) would leak hundreds of times
        assert n > 2000
        assert leaked == 0
        assert p.poll() is None
    finally:
        assert stop_process(p, grace=2.0) == -signal.SIGINT


def test_wait_keeps_its_timeout_and_returns_the_exit_code(spawn):
    p = Child(['sleep', '100'])
    t0 = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        p.wait(timeout=0.3)
    assert 0.3 <= time.monotonic() - t0 < 1.0
    p.kill()
    assert p.wait(timeout=5) == -signal.SIGKILL
    q = Child(['sh', '-c', 'exit 3'])
    assert q.wait() == 3 and q.poll() == 3
