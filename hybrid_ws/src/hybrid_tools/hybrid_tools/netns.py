"""
Network hosts on this machine: one network namespace per node, joined by a bridge.

``hybrid run --hosts netns`` puts plant, computer, recorder (and guard) each in a namespace
of its own, so their DDS traffic crosses a real (virtual) Ethernet link instead of shared
memory or loopback.  A switch namespace holds a bridge; every host has one veth pair to it.
Addresses come from 198.18.0.0/15, the range set aside for network benchmarking (RFC 2544):
host k of run slot s is ``198.18.s.k/24``.  Nothing else is touched: no route, rule or link
outside the namespaces made here, and every one of them is removed on exit, on error and on a
signal; namespaces left by a supervisor that was killed (SIGKILL) are removed by the next one
(:func:`sweep_stale`).
"""

import os
import re
import shutil
import subprocess

from hybrid_common import topics as tp

from .errors import RunFailed

__all__ = ['HOST_NAMES', 'Netns', 'NetnsError', 'netns_unavailable', 'our_namespaces', 'SUBNET',
           'sweep_stale']

#: the addresses the hosts get: 198.18.<slot>.<k>/24 (the benchmarking range, RFC 2544)
SUBNET = '198.18.0.0/15'
#: prefix of every namespace this project makes: hyb-<supervisor pid>-<host>
PREFIX = 'hyb-'
_NAME = re.compile(r'^hyb-(\d+)-([a-z]+)$')
#: host names in address order (k = index + 1)
HOST_NAMES = tuple(tp.ROLE.values())


class NetnsError(RunFailed):
    """A namespace, link or rule could not be made (what was made is removed again)."""


def netns_unavailable():
    """Say why namespaces cannot be made here (not root, no ``ip``), or None if they can."""
    if os.geteuid() != 0:
        return 'needs root (it makes network namespaces and links)'
    if shutil.which('ip') is None:
        return "needs the 'ip' command (iproute2)"
    return None


def _ip(*args, check=True):
    p = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if check and p.returncode != 0:
        raise NetnsError(f'ip {" ".join(args)}: {p.stderr.strip() or p.returncode}')
    return p


def our_namespaces():
    """Return this project's namespaces on the machine: [(name, supervisor pid)]."""
    p = _ip('netns', 'list', check=False)
    out = []
    for line in p.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        m = _NAME.match(name)
        if m:
            out.append((name, int(m.group(1))))
    return out


def alive(pid):
    """Tell whether process ``pid`` exists (a zombie counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale():
    """Remove namespaces whose supervisor is gone (a run killed with SIGKILL); return them."""
    gone = [name for name, pid in our_namespaces() if not alive(pid)]
    for name in gone:
        _ip('netns', 'delete', name, check=False)
    return gone


class Netns:
    """
    The namespaces of one run: a switch with a bridge and one host per node.

    Parameters
    ----------
    slot : int
        1..254: the third octet of the hosts' addresses (the run's ROS domain id, so runs at
        the same time never share addresses).
    hosts : sequence of str
        Host names: those of :data:`HOST_NAMES` (a run's nodes, at 198.18.<slot>.1..5), or
        other lower-case names (machines of a test, at 198.18.<slot>.100 and on).

    """

    def __init__(self, slot, hosts=HOST_NAMES):
        if not 1 <= int(slot) <= 254:
            raise ValueError(f'slot must be 1..254, got {slot}')
        bad = [h for h in hosts if not re.fullmatch('[a-z]+', h)]
        if bad or len(hosts) > 150:
            raise ValueError(f'host names are lower-case letters, at most 150: {bad}')
        self.slot = int(slot)
        self.tag = f'{PREFIX}{os.getpid()}'
        self.hosts = tuple(hosts)
        self.made = []
        self.switch = f'{self.tag}-sw'

    def name(self, host):
        """Return the namespace of ``host``."""
        return f'{self.tag}-{host}'

    def _number(self, host):
        """Return k of ``host``: its place in :data:`HOST_NAMES`, else 100 + its place here."""
        if host in HOST_NAMES:
            return HOST_NAMES.index(host) + 1
        return 100 + self.hosts.index(host)

    def address(self, host):
        """Return the IPv4 address of ``host``."""
        return f'198.18.{self.slot}.{self._number(host)}'

    def link(self, host):
        """Return (device in the host, device on the switch) of ``host``'s link."""
        return 'eth0', f'sw{self._number(host)}'

    def prefix(self, host):
        """Return the command words that run a program in ``host``'s namespace."""
        return ['ip', 'netns', 'exec', self.name(host)]

    def _netns(self, name):
        _ip('netns', 'add', name)
        self.made.append(name)
        _ip('-n', name, 'link', 'set', 'lo', 'up')

    def create(self):
        """Make the switch and the hosts; on any failure remove what was made and raise."""
        sweep_stale()
        try:
            self._netns(self.switch)
            _ip('-n', self.switch, 'link', 'add', 'br0', 'type', 'bridge')
            _ip('-n', self.switch, 'link', 'set', 'br0', 'type', 'bridge',
                'mcast_snooping', '0')
            _ip('-n', self.switch, 'link', 'set', 'br0', 'up')
            for host in self.hosts:
                ns = self.name(host)
                self._netns(ns)
                inner, outer = self.link(host)
                _ip('-n', ns, 'link', 'add', inner, 'type', 'veth', 'peer', 'name', outer,
                    'netns', self.switch)
                _ip('-n', ns, 'addr', 'add', f'{self.address(host)}/24', 'dev', inner)
                _ip('-n', ns, 'link', 'set', inner, 'up')
                # DDS discovery is multicast: route it onto the link (inside the namespace)
                _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', inner)
                _ip('-n', self.switch, 'link', 'set', outer, 'master', 'br0')
                _ip('-n', self.switch, 'link', 'set', outer, 'up')
        except BaseException:
            self.close()
            raise
        return self

    def close(self):
        """Remove every namespace made (their links and rules go with them)."""
        while self.made:
            _ip('netns', 'delete', self.made.pop(), check=False)

    def __enter__(self):
        return self.create()

    def __exit__(self, *exc):
        self.close()
