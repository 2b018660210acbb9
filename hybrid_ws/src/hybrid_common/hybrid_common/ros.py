"""rclpy helpers shared by the nodes: QoS profiles, declared parameters, message packing."""

import array
import json
import os
import sys
import time

from compensators import ConfigError, LoopConfig, RunConfig
from compensators.params import LOOP_FIELDS, Param, RUN_FIELDS, RUN_PARAMETERS
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from . import exits
from . import topics as tp
from .cdr import decode_joint_state, JointStateEncoder
from .live import MAX_VIEWERS, MAX_WAIT, VIEWERS_RANGE

#: seconds between two turns of a node's match watcher that mean the process was stopped
#: (SIGSTOP, a debugger) long enough to approach the DDS participant lease (20 s)
REMATCH_GAP = 10.0

#: loop topics: reliable, deep queue; transient local, so that a peer that lost its match
#: (a process stopped past the DDS lease) gets the recent history again when it rematches
#: (receivers drop what they already have by sequence number)
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=tp.LOOP_DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: run status, recorder readiness and acknowledgements: latched for late joiners
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAG_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=100, durability=DurabilityPolicy.VOLATILE)
#: wall seconds between two live diagnostics messages of a node in a wall run
DIAG_PERIOD = 1.0
#: wall clock, digital side: only the newest state matters (older ones are dropped unread)
LATEST_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=1, durability=DurabilityPolicy.VOLATILE)

#: the loop's receivers in a wall run with best-effort readers: the newest that arrives, a lost
#: message is not waited for (the writers stay reliable, so the recorder still gets all)
BEST_EFFORT_LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                                  history=HistoryPolicy.KEEP_LAST, depth=tp.LOOP_DEPTH,
                                  durability=DurabilityPolicy.VOLATILE)
BEST_EFFORT_LATEST_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                                    history=HistoryPolicy.KEEP_LAST, depth=1,
                                    durability=DurabilityPolicy.VOLATILE)
#: the plant's output reader with ``loop_reader='reliable_newest'``: reliable, history of one
NEWEST_LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=1,
                             durability=DurabilityPolicy.VOLATILE)


def loop_reader_qos(run, latest=False):
    """Return the profile of a loop receiver (``latest``: the computer's newest-state reader)."""
    mode = run.loop_reader
    if mode == 'best_effort':
        return BEST_EFFORT_LATEST_QOS if latest else BEST_EFFORT_LOOP_QOS
    if mode == 'reliable_newest':
        return LATEST_QOS if latest else NEWEST_LOOP_QOS
    return LATEST_QOS if latest else LOOP_QOS


#: QoS of every recorded topic (the recorder subscribes with it, replay publishes with it)
TOPIC_QOS = {tp.STATE: LOOP_QOS, tp.APPLIED: LOOP_QOS, tp.OUTPUT: LOOP_QOS, tp.CLOCK: LOOP_QOS,
             tp.DIAGNOSTICS: DIAG_QOS, tp.STATUS: LATCHED_QOS, tp.GUARD_STATUS: LOOP_QOS,
             tp.EXCITATION: LOOP_QOS}

#: node-specific parameters (not part of the run configuration)
NODE_PARAMETERS = {
    'run_id': Param('run_id', 'str', '', text='identifier of the run (free text)'),
    'progress_file': Param('progress_file', 'str', '',
                           text='file the node rewrites twice a second with its progress '
                                '(watchdog)'),
    'wait_for_recorder': Param('wait_for_recorder', 'bool', True,
                               text='plant: start only when the recorder is ready; lockstep: pace '
                                    'to the recorder'),
    'startup_timeout': Param('startup_timeout', 'float', 60.0, 1.0, 3600.0,
                             text='plant: wall seconds to wait for peers at start'),
    'max_state_rate': Param('max_state_rate', 'float', 2048.0, 1.0, 1.0e5,
                            text='plant, wall clock: cap on state messages per wall second'),
    'output': Param('output', 'str', '', text='recorder: MCAP file to write'),
    'force': Param('force', 'bool', False, text='recorder: replace an existing output file'),
    'flush_period': Param('flush_period', 'float', 0.5, 0.01, 60.0,
                          text='recorder: seconds between chunk flushes'),
    'live': Param('live', 'str', '',
                  text='recorder: HOST:PORT where it serves what it records to Foxglove or '
                       "Lichtblick ('' for none)"),
    'live_wait': Param('live_wait', 'float', 0.0, 0.0, MAX_WAIT,
                       text='recorder: seconds the run waits for a live viewer to subscribe '
                            'before it starts (0: it does not wait)'),
    'live_viewers': Param('live_viewers', 'int', MAX_VIEWERS, *VIEWERS_RANGE,
                          text='recorder: live viewers served at once (one more is refused)'),
}


def descriptor(p):
    """Build a read-only ParameterDescriptor with the table's range and text."""
    d = ParameterDescriptor(description=p.text + (f' ({p.describe_range()})'
                                                  if p.kind in ('float', 'int') else ''),
                            read_only=True)
    if p.kind == 'float' and p.lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi),
                                                     step=0.0)]
    elif p.kind == 'int' and p.lo is not None:
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
    return d


def _declare(node, p):
    from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                                  ParameterException)
    try:
        return node.declare_parameter(p.name, p.default, descriptor(p)).value
    except InvalidParameterValueException as e:
        raise ConfigError(f'parameter {p.name}: {_one_line(e)}') from None
    except (InvalidParameterTypeException, ParameterException, TypeError, ValueError) as e:
        raise ConfigError(f'parameter {p.name} has the wrong type: {_one_line(e)}') from None


def declare_node_parameters(node, *names):
    """Declare node-specific parameters (from :data:`NODE_PARAMETERS`); returns their values."""
    return [_declare(node, NODE_PARAMETERS[n]) for n in names]


def declare_run_config(node):
    """
    Declare the run parameters on ``node`` and build the validated RunConfig.

    Returns ``(run, run_id, progress_file)``.

    Raises
    ------
    ConfigError
        With a one-line message naming the bad parameter.

    """
    values = {p.name: _declare(node, p) for p in RUN_PARAMETERS}
    run_id, progress = declare_node_parameters(node, 'run_id', 'progress_file')
    loop = LoopConfig.from_dict({k: values[k] for k in LOOP_FIELDS})
    run = RunConfig(loop=loop, **{k: values[k] for k in RUN_FIELDS if k not in LOOP_FIELDS})
    return run, run_id, progress


def _one_line(e):
    return ' '.join(str(e).split())


class LoopNode(Node):
    """
    A node of a run: no ROS services and no QoS event handlers on its topics.

    A run's nodes take every parameter from the run's parameters file and nobody asks them
    anything over services, and their topics' QoS all come from this module, so neither the
    services (six for parameters, one for type descriptions) nor the default QoS event
    handlers (one per publisher and subscription, for incompatible-QoS warnings) serve a run.
    Each of them is one more entity that every wait of the node's executor puts into its
    wait set and scans afterwards, and a node waits once for each message it takes: with
    them, one ``spin_once`` of a node of six publishers and six subscriptions costs about
    390 us on the 2-core machine, without them 170 us (a lockstep run waits several times per
    sample in each process).  ``extra`` node keyword arguments are passed on.
    """

    def __init__(self, name, **extra):
        extra.setdefault('start_parameter_services', False)
        extra['parameter_overrides'] = list(extra.get('parameter_overrides') or []) + [
            Parameter('start_type_description_service', value=False)]
        super().__init__(name, **extra)

    def watch_matches(self, period=0.5):
        """
        Watch this node's matches, and renew its subscriptions after the process was stopped.

        Logs when a topic loses a matched peer endpoint and when it has it again (a peer that
        drops out of DDS discovery mid-run shows here first: which topic, and when).  A gap
        of more than :data:`REMATCH_GAP` between two turns of the timer means this process
        was stopped (SIGSTOP, a debugger) near the DDS participant lease: the peers may have
        dropped this participant and, not this process having dropped them, never match its
        old readers again (Fast DDS, eProsima/Fast-DDS#155); the node's subscriptions are
        then made anew (:meth:`renew_subscriptions`).  Until the timer's first turn nothing
        is judged (start-up may be slow).
        """
        matched = {}            # (kind, topic) -> (count now, the most it has had)
        last = [None]

        def check():
            if not self.context.ok():
                return              # the run is ending: nothing left to watch
            now = time.monotonic()
            if last[0] is not None and now - last[0] > REMATCH_GAP:
                self.renew_subscriptions(now - last[0])
            last[0] = now
            for kind, ents, count in (('writers', self.subscriptions,
                                       lambda e: e.get_publisher_count()),
                                      ('readers', self.publishers,
                                       lambda e: e.get_subscription_count())):
                for e in ents:
                    key = (kind, e.topic_name)
                    n = count(e)
                    was, most = matched.get(key, (n, n))
                    if n < was or (n > was and was < most):     # a loss, or back after one
                        self.get_logger().warning(f'{e.topic_name}: {n} {kind} matched '
                                                  f'(was {was})')
                    matched[key] = (n, max(n, most))
        self.create_timer(period, check)

    def renew_subscriptions(self, gap):
        """
        Make every subscription of this node anew, so that its peers match it as new.

        A writer on :data:`~hybrid_common.topics.REMATCH` is made anew as well, so that they
        learn this node's writers again too.  The peers' transient-local history (deeper than
        the lockstep window) is delivered again and the receivers drop what they already have
        by sequence number.  An attribute of the node that held an old subscription holds its
        successor.
        """
        self.get_logger().warning(f'this process was stopped for {gap:.0f} s: renewing its '
                                  'subscriptions so that its peers match them anew')
        # the writers too: a peer that dropped this participant learns its endpoints again
        # from the discovery writers' history, but a discovery writer that thinks the peer
        # has it all sends nothing until it has something new (the renewed readers are new
        # to the subscriptions' writer; a writer made here is new to the publications')
        old = getattr(self, '_rematch_pub', None)
        self._rematch_pub = self.create_publisher(JointState, tp.REMATCH, 1)
        if old is not None:
            self.destroy_publisher(old)
        new = {}
        for sub in list(self.subscriptions):
            spec = (sub.msg_type, sub.topic, sub.callback, sub.qos_profile)
            kw = {'raw': sub.raw, 'callback_group': sub.callback_group}
            self.destroy_subscription(sub)
            new[id(sub)] = self.create_subscription(*spec, **kw)
        for name, value in list(vars(self).items()):
            if id(value) in new:
                setattr(self, name, new[id(value)])
        return new

    def create_publisher(self, *args, **kw):
        """Create a publisher as :class:`rclpy.node.Node` does, without event handlers."""
        kw.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kw)

    def create_subscription(self, *args, **kw):
        """Create a subscription as :class:`rclpy.node.Node` does, without event handlers."""
        kw.setdefault('event_callbacks', SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(*args, **kw)


def pack(msg_fields, values, stamp_s):
    """Build a JointState whose ``name`` labels ``position`` (stamp in problem seconds)."""
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = tp.to_stamp(stamp_s)
    m.header.frame_id = tp.FRAME_ID
    m.name = list(msg_fields)
    # an array of doubles is taken as it is (a list is checked element by element in Python
    # and converted again for the middleware: about 130 us against 20 for a block of 500)
    m.position = array.array('d', values)
    return m


def unpack(msg):
    """Return the dict name -> value of a packed JointState."""
    return dict(zip(msg.name, msg.position))


class RawPacker:
    """
    A wall loop's per-step messages of one layout, serialized here (what :func:`pack` builds).

    ``publish(bytes)`` hands the middleware the CDR bytes as they are: no message object to
    build and convert per step (about 40 us of a fine step's 80 in the plant; the bytes are
    rclpy's own, ``tests/unit/test_cdr.py``).
    """

    def __init__(self, fields):
        self.encoder = JointStateEncoder(tuple(fields), tp.FRAME_ID)

    def pack(self, values, stamp_s):
        """Return the serialized JointState of these positions, stamped ``stamp_s``."""
        sec, nanosec = tp.to_stamp(stamp_s)
        return self.encoder.encode(sec, nanosec, values)


def unpack_raw(data):
    """Return the dict name -> value of a serialized JointState (CdrError if it is none)."""
    _, names, pos = decode_joint_state(data)
    return dict(zip(names, pos))


def take_all(sub):
    """
    Take every message waiting at ``sub`` (created with ``raw=True``): a list of (bytes, info).

    For a frame thread that reads a reader no executor spins; empty if the reader is
    destroyed (shutdown).
    """
    got = []
    try:
        with sub.handle:
            while True:
                info = sub.handle.take_message(sub.msg_type, True)
                if info is None:
                    return got
                got.append(info)
    except RuntimeError:          # InvalidHandle: destroyed at shutdown
        return got


def status_json(**kw):
    return json.dumps(kw, sort_keys=True)


def init_or_report(name, args=None):
    """
    rclpy.init for a node process; a bad --ros-args is one error line (False), no traceback.

    Also ties the process to the run that started it (it gets SIGTERM when that process
    dies) and shortens the interpreter's thread switch interval so that the real-time frame
    threads get the interpreter promptly when their deadline comes.
    """
    die_with_parent()
    sys.setswitchinterval(2e-4)
    try:
        rclpy.init(args=args)
        return True
    except (RuntimeError, ValueError) as e:   # every rclpy init error is a RuntimeError
        print(f'{name}: error: ' + ' '.join(str(e).split())[:300], file=sys.stderr)
        return False


def run_node(name, make, args=None, run=None, finish=None, errors=None):
    """
    Run a node process's whole life and return its exit status (the pattern every node shares).

    ``rclpy.init`` first (bad ``--ros-args``: one line, :data:`~exits.EXIT_BAD_PARAM`), then
    ``make()`` builds the node and ``run(node, executor)`` returns the status.  By default it
    spins until the context shuts down: :data:`~exits.EXIT_DONE` when the node ended itself
    (``node.exited_alone``), :data:`~exits.EXIT_SIGNAL` when a signal or the supervisor
    ended it.  ``finish(node, code)`` tears down what the node started (threads, files) before
    the node is destroyed and may change the status (a recording that could not be closed).

    A :class:`~compensators.ConfigError` is one line and ``EXIT_BAD_PARAM``; ``errors`` maps
    other exception types to a status (an exception without a message was reported where it
    was raised).  Ctrl-C and an external shutdown are ``EXIT_SIGNAL``.  Anything else is a
    defect and keeps its traceback.
    """
    if not init_or_report(name, args):
        return exits.EXIT_BAD_PARAM
    table = {ConfigError: exits.EXIT_BAD_PARAM, **(errors or {})}
    node = None
    code = exits.EXIT_FAILED
    try:
        node = make()
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        code = (run or _spin_until_shutdown)(node, ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = exits.EXIT_SIGNAL
    except tuple(table) as e:
        code = next(c for kind, c in table.items() if isinstance(e, kind))
        if str(e):
            print(f'{name}: error: {e}', file=sys.stderr)
    finally:
        if node is not None:
            node.progress.stop()
            if finish is not None:
                code = finish(node, code)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _spin_until_shutdown(node, ex):
    ex.spin()
    # spin() returns when a signal shut the context down, or when the node ended itself
    return exits.EXIT_DONE if getattr(node, 'exited_alone', False) else exits.EXIT_SIGNAL


def die_with_parent():
    """
    If started by a supervisor, get SIGTERM when it dies (Linux PR_SET_PDEATHSIG).

    Done in the child itself after exec (not in a pre-exec hook, which is unsafe in a
    process with threads); if the supervisor is already gone, exit at once.
    """
    parent = os.environ.get(tp.PARENT_ENV)
    if not parent:
        return
    try:
        import ctypes
        import signal
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if str(os.getppid()) != parent:
        sys.exit(exits.EXIT_SIGNAL)


def diag_timer(node, callback):
    """
    Call ``callback`` every :data:`DIAG_PERIOD` wall seconds from ``node``'s executor.

    On the steady clock, whatever the node's own clock.  A wall run's live diagnostics come
    from here, never from its frame or tick thread: built and published there they delayed
    the next frame once a second (the computer's by 0.7-1.1 T at 2 ms, ``scripts/
    bench_stalls``); from the executor that thread waits for the GIL at most the switch
    interval.
    """
    return node.create_timer(DIAG_PERIOD, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def make_thread_realtime(priority=20):
    """
    Give the calling thread SCHED_FIFO priority where the OS allows it; True if it did.

    The frame threads sleep until absolute deadlines; real-time scheduling makes them wake
    on time even when the other loop processes keep both cores busy.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError):
        return False


class CpuMeter:
    """
    The CPU time this process spends in a run, against the run's wall time.

    ``start()`` at the run's first instant; :meth:`report` is the final status's share:
    ``cpu_s`` (user and system time of every thread of the process since the start),
    ``run_wall_s``, and their ratio ``cpu_share`` (1.0: one core busy all the run).
    """

    def __init__(self):
        self.t0 = self.cpu0 = None

    def start(self):
        self.t0, self.cpu0 = time.monotonic(), time.process_time()

    def report(self):
        """Return the dict of the figures (empty before :meth:`start`)."""
        if self.t0 is None:
            return {}
        wall = time.monotonic() - self.t0
        cpu = time.process_time() - self.cpu0
        return {'cpu_s': cpu, 'run_wall_s': wall,
                'cpu_share': cpu / wall if wall > 0 else 0.0}


def quiet_memory():
    """
    Keep long garbage-collection passes out of a wall-clock loop.

    Collects once and moves every object made during start-up out of the collector's sight
    (``gc.freeze``): a later pass looks only at what the run allocates, which reference
    counting mostly frees.  Collection stays on (a run may last a day).  Memory is not locked:
    ``mlockall`` made the loop processes' allocations fault in eagerly and the recorder lost
    messages at 2 ms in two runs of five.
    """
    import gc
    gc.collect()
    gc.freeze()


def make_process_realtime(priority=10):
    """
    Give every thread of this process SCHED_FIFO priority where the OS allows it (True if so).

    For the wall-clock loop: the output a computer releases travels through the middleware's
    receive threads and the plant's executor before it takes effect, and on a busy machine
    each of those waits for a core behind ordinary processes.  The frame threads keep the
    higher priority of :func:`make_thread_realtime`; every thread here only waits for I/O.
    """
    return schedule_process(getattr(os, 'SCHED_FIFO', None), priority)


def schedule_process(policy, priority=0):
    """Set every thread of this process to ``policy`` at ``priority``; True if all took it."""
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return False
    ok = policy is not None
    for tid in tids if ok else ():
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
        except OSError:
            ok = False
    return ok


#: seconds a node started without a supervisor stays up after its final report
STANDALONE_GRACE = 5.0


def exit_when_done_alone(node, finished, grace=STANDALONE_GRACE):
    """
    Let a node that no supervisor started end itself once its part of the run is over.

    ``finished()`` tells whether the node has published its final report; ``grace`` seconds
    later (time for every host to take that report) the node's context is shut down, so
    ``spin()`` returns, and ``node.exited_alone`` is True (exit status 0).  Under ``hybrid
    run`` (which stops the nodes itself) nothing happens.
    """
    node.exited_alone = False
    if os.environ.get(tp.PARENT_ENV):
        return
    since = []

    def check():
        if not finished():
            return
        now = time.monotonic()
        if not since:
            since.append(now)
        elif now - since[0] >= grace:
            node.exited_alone = True
            node.context.try_shutdown()
    # a steady clock: in lockstep the node's own clock is the plant's /clock, which stops
    node.create_timer(0.2, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
