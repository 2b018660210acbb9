"""
Link faults applied to a run's namespaces (:class:`compensators.link.LinkFaults`).

* loss: an nftables rule in the sending host's namespace drops that share of the packets
  addressed to the other host (``numgen random``, the kernel's own generator: not seedable);
* rate: a token bucket (``tc tbf``) under a ``prio`` qdisc on the sending host's link, with a
  filter for the other host's address, so only that traffic is limited;
* outage: the computer host's link goes down at T wall seconds after the plant's first state
  and up again D seconds later (a thread of the supervisor; the plant's progress file, which
  it rewrites twice a second, says when its first state went out).

Everything lives inside the run's namespaces, so removing them removes it; the outage thread
brings the link up again and stops when the run ends.
"""

import os
import shutil
import subprocess
import threading
import time

from compensators.link import LOSS_STEP
from hybrid_common import topics as tp
from hybrid_common.progress import read_progress

from .netns import NetnsError

__all__ = ['LinkFaultsApplied']


def _run(cmd, stdin=None):
    p = subprocess.run(cmd, input=stdin, capture_output=True, text=True, timeout=30)
    if p.returncode != 0:
        raise NetnsError(f'{" ".join(cmd[:6])}: {p.stderr.strip() or p.returncode}')


class LinkFaultsApplied:
    """
    Apply a run's link faults inside its namespaces (a context manager).

    Parameters
    ----------
    net : Netns
    faults : LinkFaults or None

    """

    def __init__(self, net, faults):
        self.net, self.faults = net, faults
        self.thread = None
        self.stop = threading.Event()
        self.events = []              # (wall time, what) of the outage

    def _senders(self):
        d = self.faults.direction
        pairs = [('computer', 'plant'), ('plant', 'computer')]
        if d == 'to_plant':
            pairs = pairs[:1]
        elif d == 'to_computer':
            pairs = pairs[1:]
        return pairs

    def __enter__(self):
        f = self.faults
        if f is None:
            return self
        if f.loss:
            if shutil.which('nft') is None:
                raise NetnsError("link loss needs nftables ('nft'); scripts/setup installs it")
            for src, dst in self._senders():
                share = int(round(f.loss / LOSS_STEP))          # of 1 000 000
                rules = ('table inet hybrid_link {\n  chain out {\n'
                         '    type filter hook output priority 0; policy accept;\n'
                         f'    ip daddr {self.net.address(dst)} numgen random mod 1000000 < '
                         f'{share} drop\n  }}\n}}\n')
                _run(self.net.prefix(src) + ['nft', '-f', '-'], stdin=rules)
        if f.rate is not None:
            for src, dst in self._senders():
                dev = self.net.link(src)[0]
                ns = self.net.name(src)
                rate = f'{int(f.rate)}bit'
                burst = max(1600, int(f.rate / 8 / 100))          # 10 ms of bytes
                _run(['tc', '-n', ns, 'qdisc', 'add', 'dev', dev, 'root', 'handle', '1:', 'prio'])
                _run(['tc', '-n', ns, 'qdisc', 'add', 'dev', dev, 'parent', '1:3', 'handle',
                      '30:', 'tbf', 'rate', rate, 'burst', str(burst), 'latency', '200ms'])
                _run(['tc', '-n', ns, 'filter', 'add', 'dev', dev, 'parent', '1:', 'protocol',
                      'ip', 'prio', '1', 'u32', 'match', 'ip', 'dst',
                      f'{self.net.address(dst)}/32', 'flowid', '1:3'])
        return self

    def start(self, progress_dir):
        """Start the outage timer (if any), counted from the plant's first state."""
        f = self.faults
        if f is None or f.outage_at is None:
            return
        self.thread = threading.Thread(target=self._outage, args=(progress_dir,),
                                       name='link-outage', daemon=True)
        self.thread.start()

    def _set(self, state):
        ns, dev = self.net.name('computer'), self.net.link('computer')[0]
        subprocess.run(['ip', '-n', ns, 'link', 'set', dev, state], capture_output=True,
                       timeout=30)
        self.events.append((time.monotonic(), state))

    def _outage(self, progress_dir):
        f = self.faults
        while not self.stop.is_set():
            p = read_progress(os.path.join(progress_dir, tp.PLANT + '.json'))
            if p is not None and p.get('count', 0) > 0:
                break
            self.stop.wait(0.02)
        if self.stop.wait(f.outage_at):
            return
        self._set('down')
        self.stop.wait(f.outage_for)
        self._set('up')

    def __exit__(self, *exc):
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=10)
            if self.events and self.events[-1][1] == 'down':
                self._set('up')
