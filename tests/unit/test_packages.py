"""
The workspace's structure: no import cycle, every import declared, names that agree.

Static checks (the sources' syntax trees and the package manifests), no ROS and no DDS.
Rules checked:

* no import cycle between modules, counting imports inside functions too (an import of a
  package's ``__init__`` for re-exported names is not an edge back into the package);
* the packages import each other only downwards (``compensators`` imports no project
  package; ``hybrid_common`` only ``compensators``; the nodes and tools never each other);
* every third-party or ROS import of a package's code is an ``exec_depend`` of its
  ``package.xml``, and every import of its ``test/`` a ``test_depend``;
* each node's executable, module file and ROS node name are one name, and its class is
  that name in CamelCase plus ``Node``;
* inside ``hybrid_tools`` the command-line layer (:data:`COMMAND_LINE`: the parser, the
  options, the commands) sits on top: no other module imports it or raises its
  ``UsageError`` (a lower module says what is wrong; the command line turns it into exit 2).
"""

import ast
import os
import re
import sys
import xml.etree.ElementTree as ET

from hybrid_common import topics as tp
from paths import REPO
import pytest

SRC = os.path.join(REPO, 'hybrid_ws',
                   'src')
PACKAGES = sorted(d for d in os.listdir(SRC) if os.path.isfile(os.path.join(SRC, d,
                                                                            'package.xml')))
#: project packages each may import (the layering)
ALLOWED = {
    'compensators': set(),
    'hybrid_common': {'compensators'},
    'analog_node': {'compensators', 'hybrid_common'},
    'digital_node': {'compensators', 'hybrid_common'},
    'hybrid_recorder': {'compensators', 'hybrid_common'},
    'stability_guard': {'compensators', 'hybrid_common'},
    'link_emulator': {'compensators', 'hybrid_common'},
    'hybrid_tools': {'compensators', 'hybrid_common'},
}
#: the modules of hybrid_tools' command-line layer (options, validators, the commands)
COMMAND_LINE = ('hybrid_tools.cli', 'hybrid_tools.commands', 'hybrid_tools.args',
                'hybrid_tools.runfile', 'hybrid_tools.plantfile', 'hybrid_tools.startnode',
                'hybrid_tools.__main__')
#: Python import name -> the manifest key that provides it (where the two differ)
MANIFEST_KEY = {'numpy': 'python3-numpy', 'matplotlib': 'python3-matplotlib',
                'mcap': 'python3-mcap', 'mcap_ros2': 'python3-mcap-ros2-support',
                'zstandard': 'python3-zstandard', 'yaml': 'python3-yaml',
                'pytest': 'python3-pytest', 'distributed': 'python3-distributed',
                'scipy': 'python3-scipy', 'websockets': 'python3-websockets'}


def _modules(pkg):
    """Map dotted module name -> source path for one package's code (not its tests)."""
    root = os.path.join(SRC, pkg)
    out = {}
    for d, _, files in os.walk(os.path.join(root, pkg)):
        for f in files:
            if f.endswith('.py'):
                rel = os.path.relpath(os.path.join(d, f), root)[:-3].split(os.sep)
                if rel[-1] == '__init__':
                    rel = rel[:-1]
                out['.'.join(rel)] = os.path.join(d, f)
    return out


ALL_MODULES = {}
for _p in PACKAGES:
    ALL_MODULES.update(_modules(_p))


def _imports(path, module):
    """Every module name ``path`` imports (absolute, relative resolved; any depth)."""
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    is_pkg = path.endswith('__init__.py')
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split('.')
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            names.append(target)
            names += [f'{target}.{a.name}' for a in node.names
                      if f'{target}.{a.name}' in ALL_MODULES]
    return names


def _graph():
    graph = {}
    for mod, path in ALL_MODULES.items():
        edges = set()
        for name in _imports(path, mod):
            if name in ALL_MODULES and name != mod and not mod.startswith(name + '.'):
                edges.add(name)
        graph[mod] = edges
    return graph


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_check_finds_a_cycle():
    # the checker itself: a two-module loop and a three-module loop are found, a chain is not
    g = {'a': {'b'}, 'b': {'a'}, 'c': {'d'}, 'd': {'e'}, 'e': {'c'}, 'f': {'a'}}
    assert sorted(_cycles(g)) == [['a', 'b'], ['c', 'd', 'e']]
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': set()}) == []


def test_no_import_cycle():
    assert _cycles(_graph()) == []


def test_packages_import_downwards_only():
    wrong = []
    for mod, edges in _graph().items():
        pkg = mod.split('.')[0]
        for e in edges:
            other = e.split('.')[0]
            if other != pkg and other not in ALLOWED[pkg]:
                wrong.append(f'{mod} imports {e}')
    assert wrong == []


def _in_command_line(mod):
    return any(mod == m or mod.startswith(m + '.') for m in COMMAND_LINE)


def test_hybrid_tools_command_line_is_the_top_layer():
    wrong = []
    for mod, edges in _graph().items():
        if mod.startswith('hybrid_tools') and not _in_command_line(mod):
            wrong += [f'{mod} imports {e}' for e in sorted(edges) if _in_command_line(e)]
            tree = ast.parse(open(ALL_MODULES[mod], encoding='utf-8').read())
            wrong += [f"{mod} line {n.lineno}: UsageError is the command line's" for n in
                      ast.walk(tree) if isinstance(n, ast.Name) and n.id == 'UsageError'
                      and not mod.endswith('.errors')]
    assert wrong == []


def test_the_layer_check_finds_a_violation(monkeypatch):
    graph = _graph()
    graph['hybrid_tools.launch'] = graph['hybrid_tools.launch'] | {'hybrid_tools.args'}
    monkeypatch.setattr(sys.modules[__name__], '_graph', lambda: graph)
    with pytest.raises(AssertionError, match='launch imports hybrid_tools.args'):
        test_hybrid_tools_command_line_is_the_top_layer()


def _manifest(pkg):
    root = ET.parse(os.path.join(SRC, pkg, 'package.xml')).getroot()
    assert root.get('format') == '3', f'{pkg}: package.xml format 3'

    def deps(*tags):
        return {e.text.strip() for t in tags for e in root.iter(t)}
    return deps('exec_depend', 'depend'), deps('test_depend', 'depend')


def _third_party(paths, own):
    names = set()
    for path in paths:
        tree = ast.parse(open(path, encoding='utf-8').read(), path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names.add(node.module.split('.')[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != own}


@pytest.mark.parametrize('pkg', PACKAGES)
def test_every_import_is_declared(pkg):
    run_deps, test_deps = _manifest(pkg)
    code = _third_party(_modules(pkg).values(), pkg)
    tdir = os.path.join(SRC, pkg, 'test')
    tests = _third_party([os.path.join(tdir, f) for f in os.listdir(tdir) if f.endswith('.py')],
                         pkg)
    missing = sorted(MANIFEST_KEY.get(n, n) for n in code
                     if MANIFEST_KEY.get(n, n) not in run_deps)
    assert missing == [], f'{pkg}/package.xml lacks exec_depend {missing}'
    missing = sorted(MANIFEST_KEY.get(n, n) for n in tests
                     if MANIFEST_KEY.get(n, n) not in test_deps | run_deps)
    assert missing == [], f'{pkg}/package.xml lacks test_depend {missing}'
    for linter in ('ament_flake8', 'ament_pep257', 'python3-pytest'):
        assert linter in test_deps, f'{pkg}: test_depend {linter}'


@pytest.mark.parametrize('name,module', tp.NODE_MODULES)
def test_node_names_agree(name, module):
    pkg, mod = module.split('.')
    assert mod == name                                  # module file = node name
    setup = open(os.path.join(SRC, pkg, 'setup.py'), encoding='utf-8').read()
    assert f"'{name} = {module}:main'" in setup          # executable = node name
    src = open(os.path.join(SRC, pkg, pkg, mod + '.py'), encoding='utf-8').read()
    cls = ''.join(w.capitalize() for w in name.split('_')) + 'Node'
    # every node of a run is a LoopNode (hybrid_common.ros: no services, no QoS event handlers)
    assert re.search(rf'^class {cls}\(LoopNode\):', src, re.M), f'{module} defines class {cls}'
    const = {tp.PLANT: 'PLANT', tp.COMPUTER: 'COMPUTER', tp.RECORDER: 'RECORDER',
             tp.GUARD: 'GUARD', tp.LINK: 'LINK'}[name]
    assert f'super().__init__(tp.{const})' in src        # ROS node name = the same name


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_layout(pkg):
    root = os.path.join(SRC, pkg)
    for f in (f'resource/{pkg}', 'setup.cfg', 'setup.py', 'test/test_flake8.py',
              'test/test_pep257.py', f'{pkg}/__init__.py'):
        assert os.path.isfile(os.path.join(root, f)), f'{pkg}: {f}'
    cfg = open(os.path.join(root, 'setup.cfg'), encoding='utf-8').read()
    assert f'script_dir=$base/lib/{pkg}' in cfg and f'install_scripts=$base/lib/{pkg}' in cfg
