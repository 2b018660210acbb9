"""ros2msg schema text with all dependent definitions, as the ROS 2 tools write it."""

import os
import re
import sys

_BUILTIN = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
            'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
SEP = '=' * 80


def _share_dirs():
    dirs = []
    for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if p:
            dirs.append(os.path.join(p, 'share'))
    dirs.append(os.path.join(sys.prefix, 'share'))
    return dirs


def msg_text(pkg, name):
    """Raw text of ``pkg/msg/name.msg`` from the installed share directories."""
    for d in _share_dirs():
        path = os.path.join(d, pkg, 'msg', name + '.msg')
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as fh:
                return fh.read()
    raise FileNotFoundError(f'message definition {pkg}/msg/{name}.msg not found')


def _deps(pkg, text):
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in parts[1]:
            continue   # constants
        typ = re.sub(r'\[.*?\]$', '', parts[0])
        typ = re.sub(r'<=\d+$', '', typ)
        if typ in _BUILTIN:
            continue
        if typ == 'Header':
            out.append(('std_msgs', 'Header'))
        elif '/' in typ:
            p, n = typ.split('/')[0], typ.split('/')[-1]
            out.append((p, n))
        else:
            out.append((pkg, typ))
    return out


def full_definition(type_name):
    """Definition of ``pkg/msg/Name`` followed by every dependency once (depth first)."""
    pkg, _, name = type_name.split('/')
    main = msg_text(pkg, name)
    seen, parts = set(), []

    def walk(p, n, text):
        for dp, dn in _deps(p, text):
            if (dp, dn) in seen:
                continue
            seen.add((dp, dn))
            t = msg_text(dp, dn)
            parts.append(f'{SEP}\nMSG: {dp}/{dn}\n{t.rstrip()}\n')
            walk(dp, dn, t)

    walk(pkg, name, main)
    return main.rstrip() + '\n' + ''.join(parts)


def qos_yaml(profile):
    """offered_qos_profiles YAML in the form rosbag2 writes (a list of one profile)."""
    def dur(d):
        ns = d.nanoseconds
        if ns <= 0 or ns >= 2 ** 63 - 1:
            return {'sec': 2147483647, 'nsec': 4294967295}
        return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}
    items = {
        'history': int(profile.history), 'depth': int(profile.depth),
        'reliability': int(profile.reliability), 'durability': int(profile.durability),
        'deadline': dur(profile.deadline), 'lifespan': dur(profile.lifespan),
        'liveliness': int(profile.liveliness),
        'liveliness_lease_duration': dur(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': 'false',
    }
    lines = []
    first = True
    for k, v in items.items():
        prefix = '- ' if first else '  '
        first = False
        if isinstance(v, dict):
            lines.append(f'{prefix}{k}:')
            lines.append(f'    sec: {v["sec"]}')
            lines.append(f'    nsec: {v["nsec"]}')
        else:
            lines.append(f'{prefix}{k}: {v}')
    return '\n'.join(lines) + '\n'
