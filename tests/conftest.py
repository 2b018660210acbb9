"""
Test tiers, decided by what a test uses rather than by hand.

A test may start a child process only through one of the fixtures in :data:`GRANTS`; the
fixture gives the test its markers (``process`` for any child, ``integration`` for node processes
over DDS, ``netns`` for network namespaces, ``cluster`` for a Dask cluster).  Everywhere else
``subprocess``, ``os.fork`` and ``os.system`` raise :class:`ProcessNotGranted`, so a new test that
starts a process without saying so fails in every tier instead of slipping into the fast one.
``./scripts/test --fast`` runs ``-m "not process"``.  The markers cannot be written by hand
(collection stops with the fixture to request instead); ``tests/unit/`` holds exactly the tests
that start no process (the fast tier), ``tests/integration/`` the others.

A test that runs a loop on the wall clock requests ``wall_clock`` (marker ``wall``):
``scripts/test`` runs the ``wall`` tests first, one at a time on a quiet machine, then every
other test two at a time (a lockstep run is exact under any load, so they share the cores).  A
wall-clock run in a test without it (started in the test's process, or ``--clock wall`` given to
the ``cli`` fixture) fails, so a timing test cannot slip into the parallel phase.
"""

import _posixsubprocess
import os
import signal
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(HERE, 'support'))

#: fixture -> the markers a test that uses it (directly or through another fixture) carries
GRANTS = {
    'spawn': ('process',),
    'cli': ('process',),
    'nodes': ('process', 'integration'),
    'netns_root': ('process', 'integration', 'netns'),
    'dask_cluster': ('process', 'cluster'),
    'wall_clock': ('process', 'integration', 'wall'),
}
TIER_MARKERS = frozenset(m for marks in GRANTS.values() for m in marks)


class ProcessNotGranted(RuntimeError):
    """A test started a child process without a fixture of :data:`GRANTS`."""


class WallClockNotGranted(RuntimeError):
    """A test built a wall-clock run without requesting ``wall_clock``."""


def _wall_refused(what):
    return WallClockNotGranted(
        f'this test runs a loop on the wall clock ({what}) but does not request the wall_clock '
        'fixture (tests/conftest.py): request it so the test runs alone, not beside another')


class _Tiers:
    """
    Holds what the running test may start and turns every way of starting a child into a check.

    ``subprocess`` (its own binding ``subprocess._fork_exec``) and ``multiprocessing``'s spawn
    go through ``_posixsubprocess.fork_exec`` or ``os.posix_spawn``; the fork start method and
    ``os.system`` are covered on their own.  A linter may fork (flake8 checks files in parallel)
    but start nothing else.
    """

    def __init__(self):
        self.allowed = 'all'        # collection and session set-up may start what they like
        self.wall = True            # whether a wall-clock run may be built now
        self.real = {}

    def install_wall_check(self):
        """Make a wall-clock run fail in a test that did not request ``wall_clock``."""
        try:
            from hybrid_tools import launch
        except ImportError:         # the workspace is not built: the tests say so themselves
            return
        real = launch.write_params      # every run's parameters file, in a pool too

        def write_params(path, run, *args, **kw):
            if run.clock == 'wall' and not self.wall:
                raise _wall_refused("a run with clock='wall'")
            return real(path, run, *args, **kw)
        launch.write_params = write_params

    def install(self):
        for owner, attr, name in ((_posixsubprocess, 'fork_exec', 'fork_exec'),
                                  (subprocess, '_fork_exec', 'fork_exec'),
                                  (os, 'posix_spawn', 'posix_spawn'),
                                  (os, 'posix_spawnp', 'posix_spawnp'), (os, 'fork', 'fork'),
                                  (os, 'system', 'system')):
            real = getattr(owner, attr)
            self.real[f'{owner.__name__}.{attr}'] = real
            setattr(owner, attr, self._guarded(name, real))

    def _guarded(self, name, real):
        def guarded(*args, **kw):
            if self.allowed != 'all' and not (self.allowed == 'fork' and name == 'fork'):
                what = args[0] if name == 'fork_exec' and args else name
                if isinstance(what, (list, tuple)):
                    what = ' '.join(os.fsdecode(a) for a in what)
                raise ProcessNotGranted(
                    f'this test starts a process ({str(what)[:80]}) but requests none of the '
                    f'fixtures {", ".join(sorted(GRANTS))} (tests/conftest.py); request the one '
                    'that fits so it is marked and kept out of the fast tier')
            return real(*args, **kw)
        return guarded

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.wall = item.get_closest_marker('wall') is not None
        if item.get_closest_marker('process') is not None:
            self.allowed = 'all'
        elif item.get_closest_marker('linter') is not None:
            self.allowed = 'fork'
        else:
            self.allowed = 'none'
        try:
            yield
        finally:
            self.allowed = 'all'
            self.wall = True


def undo_inherited_ignores():
    """
    Give SIGINT, SIGHUP and SIGQUIT back their default action in the test process.

    A suite started in the background by a non-interactive shell (``cmd &``) or under
    ``nohup`` inherits them ignored, and so does every process a test starts (an ignored
    signal stays ignored across exec): a test's Ctrl-C to a run then does nothing, as a
    program started so must do (two fresh-clone suites started with ``(nohup ... &)`` failed
    on it).  The test process takes Python's own SIGINT handler; its children the default.
    """
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    for s in (signal.SIGHUP, signal.SIGQUIT):
        if signal.getsignal(s) == signal.SIG_IGN:
            signal.signal(s, signal.SIG_DFL)


def pytest_configure(config):
    os.environ.setdefault('MPLBACKEND', 'Agg')
    undo_inherited_ignores()
    try:        # matplotlib builds its font cache with fc-list on first use: do it here, once
        import matplotlib.font_manager  # noqa: F401
    except ImportError:
        pass
    tiers = _Tiers()
    tiers.install()
    tiers.install_wall_check()
    config.pluginmanager.register(tiers, 'hybrid-test-tiers')


def pytest_collection_modifyitems(config, items):
    bad = []
    for item in items:
        by_hand = {m.name for m in item.iter_markers() if m.name in TIER_MARKERS}
        if by_hand:
            bad.append(f'{item.nodeid}: marker {", ".join(sorted(by_hand))} is given by a '
                       f'fixture ({", ".join(sorted(GRANTS))}), not by hand')
        marks = {m for name in item.fixturenames for m in GRANTS.get(name, ())}
        for m in sorted(marks):
            item.add_marker(m)
        rel = os.path.relpath(str(item.path), HERE)
        if rel.startswith(os.pardir) and item.get_closest_marker('linter') is None:
            bad.append(f'{item.nodeid}: a package test folder holds its linters only; other tests '
                       'live under tests/')
        if marks and rel.startswith('unit' + os.sep):
            bad.append(f'{item.nodeid} starts processes ({", ".join(sorted(marks))}): it '
                       'belongs under tests/integration/')
        if not marks and rel.startswith('integration' + os.sep):
            bad.append(f'{item.nodeid} starts no process: it belongs under tests/unit/')
    if bad:
        raise pytest.UsageError('test tiers:\n  ' + '\n  '.join(bad))


def run_hybrid(*args, timeout=120, cwd=REPO, **kw):
    """Run ``python -m hybrid_tools ARGS`` as a user would; text output captured."""
    return subprocess.run([sys.executable, '-m', 'hybrid_tools', *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, **kw)


@pytest.fixture
def hybrid_main(capsys, monkeypatch):
    """
    Run ``hybrid``'s ``main()`` in this process; each call gives a CompletedProcess.

    It starts no interpreter, so the bad-input cases of every command cost milliseconds; the
    real path (interpreter, imports, exit status) is kept by one child-process test per command
    (``tests/integration/test_cli_smoke.py``).  The folder is the repository's, as for ``cli``.
    """
    from hybrid_tools.cli import main
    monkeypatch.chdir(REPO)

    def run(*args):
        capsys.readouterr()
        rc = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(list(args), rc, out, err)
    return run


@pytest.fixture(scope='session')
def spawn():
    """Grant child processes of any kind (a shell, ``pgrep``, busy loops); marks ``process``."""
    return subprocess


def _says_wall(args):
    """Tell whether command-line ``args`` ask for a wall-clock run (``--clock wall``)."""
    return any(a == '--clock=wall' or (a == '--clock' and b == 'wall')
               for a, b in zip(args, list(args[1:]) + ['']))


#: commands that start node processes (or publish over DDS) when their input is good
NODE_COMMANDS = frozenset({'run', 'sweep', 'scenario', 'replay'})


@pytest.fixture
def cli(spawn, request):
    """
    Run the ``hybrid`` command in a child process (keywords ``timeout``, ``cwd``, ...).

    Its node processes are grandchildren no guard of this process sees, so a test that runs a
    command of :data:`NODE_COMMANDS` (or ``--measured``) must request ``nodes`` as well.
    """
    def run(*args, **kw):
        args = [str(a) for a in args]
        starts_nodes = bool(args) and (args[0] in NODE_COMMANDS or '--measured' in args)
        if starts_nodes and request.node.get_closest_marker('integration') is None:
            raise ProcessNotGranted(f'hybrid {args[0]} starts node processes: request the '
                                    '"nodes" fixture as well')
        if _says_wall(args) and request.node.get_closest_marker('wall') is None:
            raise _wall_refused(' '.join(args)[:80])
        return run_hybrid(*args, **kw)
    return run


@pytest.fixture(scope='session')
def nodes(spawn):
    """Grant node processes over DDS (``run_loop``, pools, ``hybrid run``); marks integration."""
    return subprocess


@pytest.fixture(scope='session')
def netns_root(nodes):
    """Grant network namespaces (skipped without root or iproute2); marks ``netns``."""
    import shutil
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root')
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    return subprocess


@pytest.fixture(scope='session')
def wall_clock(nodes):
    """Grant loops on the wall clock (run alone by ``scripts/test``); marks ``wall``."""
    return subprocess


@pytest.fixture(scope='module')
def dask_cluster(nodes):
    """Start a local Dask cluster of two worker processes; yield the scheduler's address."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c.scheduler_address
