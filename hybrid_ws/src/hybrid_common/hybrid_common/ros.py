"""rclpy helpers shared by the nodes: QoS profiles, declared parameters, message packing."""

import json
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from compensators import ConfigError, LoopConfig, RunConfig

#: loop topics: reliable, deep queue, so a burst never drops a message
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=5000, durability=DurabilityPolicy.VOLATILE)
#: run status and recorder readiness: latched for late joiners
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAG_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=100, durability=DurabilityPolicy.VOLATILE)


def _fr(lo, hi):
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _desc(text, fr=None, ir=None, read_only=True):
    d = ParameterDescriptor(description=text, read_only=read_only)
    if fr is not None:
        d.floating_point_range = _fr(*fr)
    if ir is not None:
        d.integer_range = [IntegerRange(from_value=int(ir[0]), to_value=int(ir[1]), step=1)]
    return d


#: name -> (default, descriptor): every process of a run declares the same set
RUN_PARAMETERS = {
    'mq': (-1.0, _desc('damping derivative M_Q (1/s), <= 0', fr=(-1000.0, 0.0))),
    'ma': (-1.0, _desc('stiffness derivative M_alpha (1/s^2), < 0', fr=(-1.0e6, -1.0e-12))),
    'period': (0.31415926535897931, _desc('sample period T (problem s)', fr=(1.0e-6, 1.0e3))),
    'tau_over_t': (1.0, _desc('computation delay tau as a multiple of T', fr=(0.0, 50.0))),
    'compensator': ('delay', _desc('compensator name (see hybrid --help)')),
    'q0': (0.0, _desc('initial Q (rad/s)', fr=(-1.0e6, 1.0e6))),
    'alpha0': (1.0, _desc('initial alpha (rad)', fr=(-1.0e6, 1.0e6))),
    'clock': ('lockstep', _desc('lockstep (simulated /clock, deterministic) or wall (real timers)')),
    'time_scale': (1.0, _desc('problem seconds per wall second (wall clock)', fr=(1.0e-3, 1.0e3))),
    'cycles': (12.0, _desc('run length in cycles of wn', fr=(1.0e-3, 1.0e5))),
    'fine_steps': (50, _desc('plant steps (state messages) per sample period', ir=(1, 1000))),
    'overload': (1.0e4, _desc('overload limit on |Q| and |alpha|', fr=(1.0e-6, 1.0e300))),
    'run_id': ('', _desc('identifier of the run (free text)')),
}


def declare_run_config(node):
    """Declare the run parameters on ``node`` and build the validated RunConfig.

    Raises
    ------
    ConfigError
        With a one-line message naming the bad parameter.
    """
    from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                                  ParameterException)
    values = {}
    for name, (default, desc) in RUN_PARAMETERS.items():
        try:
            values[name] = node.declare_parameter(name, default, desc).value
        except InvalidParameterValueException as e:
            raise ConfigError(f'parameter {name}: {_one_line(e)}') from None
        except (InvalidParameterTypeException, ParameterException, TypeError) as e:
            raise ConfigError(f'parameter {name} has the wrong type: {_one_line(e)}') from None
    loop = LoopConfig(mq=values['mq'], ma=values['ma'], period=values['period'],
                      tau_over_t=values['tau_over_t'], compensator=values['compensator'],
                      q0=values['q0'], alpha0=values['alpha0'])
    return RunConfig(loop=loop, clock=values['clock'], time_scale=values['time_scale'],
                     cycles=values['cycles'], fine_steps=values['fine_steps'],
                     overload=values['overload']), values['run_id']


def _one_line(e):
    return ' '.join(str(e).split())


def pack(msg_fields, values, stamp_s):
    """A JointState whose ``name`` labels ``position`` (stamp in problem seconds)."""
    m = JointState()
    sec = math.floor(stamp_s)
    m.header.stamp.sec = int(sec)
    m.header.stamp.nanosec = min(int(round((stamp_s - sec) * 1e9)), 999_999_999)
    m.header.frame_id = 'problem_time'
    m.name = list(msg_fields)
    m.position = [float(v) for v in values]
    return m


def unpack(msg):
    """dict name -> value of a packed JointState."""
    return dict(zip(msg.name, msg.position))


def status_json(**kw):
    return json.dumps(kw, sort_keys=True)


#: wall clock, digital side: only the newest state matters (older ones are dropped unread)
LATEST_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=1, durability=DurabilityPolicy.VOLATILE)


def init_or_report(name, args=None):
    """rclpy.init for a node process; a bad --ros-args is one error line (False), no traceback.

    Also shortens the interpreter's thread switch interval so that the real-time frame
    threads get the interpreter promptly when their deadline comes.
    """
    import sys
    import rclpy
    sys.setswitchinterval(2e-4)
    try:
        rclpy.init(args=args)
        return True
    except Exception as e:  # noqa: BLE001
        print(f'{name}: error: ' + ' '.join(str(e).split())[:300], file=sys.stderr)
        return False


def make_thread_realtime(priority=20):
    """Give the calling thread SCHED_FIFO priority where the OS allows it; True if it did.

    The frame threads sleep until absolute deadlines; real-time scheduling makes them wake
    on time even when the other loop processes keep both cores busy.
    """
    import os
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError):
        return False
