"""
``scripts/start-node ROLE --params RUN.yaml``: one node of a run, on a host of its own.

For a session across machines: ``hybrid params`` writes the parameters file a run's nodes
read (the same file ``hybrid run`` writes), and on each machine ``start-node plant|computer|
recorder|guard --params RUN.yaml --domain N`` runs that node with discovery on the subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), the shared ROS domain id, and the fast-repair Fast
DDS profile of :mod:`hybrid_common.dds`.  The node replaces this process (exec), so its exit
status is the node's (:data:`hybrid_common.exits.EXIT_MEANING`).
"""

import argparse
import os
import sys
import tempfile

from hybrid_common import topics as tp
from hybrid_common.dds import PROFILE_ENV, write_profile

from .yamlfile import load_yaml, YamlRefused

__all__ = ['main', 'ROLES']

#: a parameters file is a few dozen lines
MAX_PARAMS_BYTES = 1 << 20
#: role name -> node name (``topics.ROLE``); the link emulator runs inside ``--hosts netns`` only
ROLES = {role: node for node, role in tp.ROLE.items() if node != tp.LINK}


def _fail(msg):
    print(f'start-node: error: {msg}', file=sys.stderr)
    return 2


def _not_a_run(path):
    """Return why ``path`` is not a run's parameters file, or '' if it is one."""
    from compensators import ConfigError, RunConfig
    try:
        with open(path, 'rb') as fh:
            raw = fh.read(MAX_PARAMS_BYTES + 1)
        if len(raw) > MAX_PARAMS_BYTES:
            return f'larger than {MAX_PARAMS_BYTES} bytes'
        doc = load_yaml(raw.decode('utf-8'))
    except (OSError, UnicodeDecodeError) as e:
        return getattr(e, 'strerror', None) or 'not text'
    except YamlRefused as e:
        return str(e)
    params = doc.get('/**', {}).get('ros__parameters') if isinstance(doc, dict) else None
    if not isinstance(params, dict):
        return "no '/**: ros__parameters:' section"
    try:
        RunConfig.from_dict(params)
    except (ConfigError, KeyError, TypeError, ValueError, AttributeError) as e:
        return ' '.join(str(e).split())[:160]
    return ''


def main(argv=None):
    """Check the arguments, set the environment and exec the node; 2 for bad input."""
    p = argparse.ArgumentParser(prog='start-node', description=__doc__.split('\n\n')[0])
    p.add_argument('role', help='plant, computer, recorder or guard')
    p.add_argument('--params', required=True, help="the run's parameters file (hybrid params)")
    p.add_argument('--domain', type=int, default=None,
                   help="ROS domain id shared by the run's hosts (default: ROS_DOMAIN_ID)")
    p.add_argument('--localhost', action='store_true',
                   help='discovery on this host only (all nodes on one machine)')
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code else 0
    if args.role not in ROLES:
        return _fail(f'role must be one of {", ".join(ROLES)}, got {args.role!r}')
    if not os.path.isfile(args.params) or not os.access(args.params, os.R_OK):
        return _fail(f'--params {args.params}: no such readable file')
    why = _not_a_run(args.params)
    if why:
        return _fail(f'--params {args.params}: not the parameters file of a run ({why}); '
                     'hybrid params writes one')
    domain = args.domain
    if domain is None:
        text = os.environ.get('ROS_DOMAIN_ID', '')
        if not text.strip().isdigit():
            return _fail('give --domain N (or set ROS_DOMAIN_ID): every host of the run needs '
                         'the same one')
        domain = int(text)
    lo, hi = tp.DOMAIN_RANGE
    if not lo <= domain <= hi:
        return _fail(f'--domain must be {lo}..{hi}, got {domain}')
    module = dict(tp.NODE_MODULES)[ROLES[args.role]]
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST' if args.localhost else 'SUBNET'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['PYTHONUNBUFFERED'] = '1'
    if PROFILE_ENV not in env:
        folder = os.path.join(tempfile.gettempdir(), f'hybrid-node-{os.getuid()}')
        os.makedirs(folder, exist_ok=True)
        env[PROFILE_ENV] = write_profile(folder)
    cmd = [sys.executable, '-m', module, '--ros-args', '--params-file',
           os.path.abspath(args.params)]
    os.execve(sys.executable, cmd, env)


if __name__ == '__main__':
    sys.exit(main())
