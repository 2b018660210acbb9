"""
Fast unit tests of the pure helpers (no DDS, no node process).

Independent references: PyYAML for the QoS text the recorder writes (parsed back into the
QoS profile it describes), mcap_ros2's generic decoder for the schema text (it must decode
a message serialized by rclpy with that schema alone), rclpy's QoS enums, and hand-worked
grids and paper tables.
"""

import dataclasses
import json
import signal
from types import SimpleNamespace

from compensators import (accuracy_bound, AccuracyBound, LoopConfig, roots, stability_limit,
                          StabilityLimit)
from hybrid_common import exits
from hybrid_common import topics as tp
from hybrid_common.ros import pack, TOPIC_QOS
from hybrid_recorder.schema import full_definition, qos_yaml
from hybrid_tools import paper
from hybrid_tools.args import mq_list, parse_grid
from hybrid_tools.errors import ToolError, UsageError
from hybrid_tools.processes import describe_exit
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
import yaml


@pytest.mark.parametrize('topic', sorted(TOPIC_QOS))
def test_qos_yaml_reads_back_as_the_profile(topic):
    profile = TOPIC_QOS[topic]
    (d,) = yaml.safe_load(qos_yaml(profile))
    assert HistoryPolicy(d['history']) == profile.history
    assert d['depth'] == profile.depth
    assert ReliabilityPolicy(d['reliability']) == profile.reliability
    assert DurabilityPolicy(d['durability']) == profile.durability
    # 'infinite' durations are written as rosbag2 writes them
    assert d['deadline'] == {'sec': 2147483647, 'nsec': 4294967295}
    assert d['avoid_ros_namespace_conventions'] is False


def test_schema_text_decodes_what_rclpy_serialized():
    vals = tuple(float(i) for i in range(len(tp.STATE_FIELDS)))
    msg = pack(tp.STATE_FIELDS, vals, 3.25)
    text = full_definition(tp.TYPES[tp.STATE])
    assert 'MSG: std_msgs/Header' in text and 'MSG: builtin_interfaces/Time' in text
    assert text.count('MSG: std_msgs/Header') == 1           # each dependency once

    schema = SimpleNamespace(id=1, name=tp.TYPES[tp.STATE], encoding='ros2msg',
                             data=text.encode())             # what mcap_ros2 reads of one
    decoded = DecoderFactory().decoder_for('cdr', schema)(serialize_message(msg))
    assert tuple(decoded.name) == tp.STATE_FIELDS and tuple(decoded.position) == vals
    assert decoded.header.stamp.sec == 3 and decoded.header.stamp.nanosec == 250_000_000


@pytest.mark.parametrize('text,grid', [('8:10', [8.0, 9.0, 10.0]), ('8:9:0.5', [8.0, 8.5, 9.0]),
                                       ('10,12.5,20', [10.0, 12.5, 20.0]), ('2', [2.0]),
                                       ('8:8.9:0.3', [8.0, 8.3, 8.6, 8.9])])
def test_grids(text, grid):
    assert parse_grid(text) == pytest.approx(grid)


@pytest.mark.parametrize('text', ['', '8:', '1:4', '9:8', '8:9:0', '8:9:-1', 'a:b', '8:9:1:2',
                                  'nan,10', '2:1000:1', '10,inf'])
def test_bad_grids(text):
    with pytest.raises(ValueError):
        parse_grid(text)


def test_mq_list():
    assert mq_list('-0.2, -1,-2') == [-0.2, -1.0, -2.0]
    for bad in ('', ',', '0.5', 'x', 'nan'):
        with pytest.raises(UsageError):
            mq_list(bad)


def test_results_are_frozen_and_json_ready():
    cfg = LoopConfig.make(-1.0, -1.0, samples_per_cycle=20, compensator='linear')
    lim, bnd, r = stability_limit(cfg), accuracy_bound(cfg), roots(cfg)
    assert isinstance(lim, StabilityLimit) and isinstance(bnd, AccuracyBound)
    for res in (lim, bnd, r):
        with pytest.raises(dataclasses.FrozenInstanceError):
            res.period = 1.0
    d = json.loads(json.dumps(lim.to_dict()))
    assert d['samples_per_cycle'] == lim.samples_per_cycle and not d['stable_everywhere']
    d = json.loads(json.dumps(r.to_dict()))
    assert len(d['z']) == len(d['abs_z']) == r.z.size and sum(d['principal']) == 2
    assert d['stable'] == (max(d['abs_z']) < 1)
    # the flags of both results mirror each other
    stable = stability_limit(LoopConfig.make(-1.0, -1.0, samples_per_cycle=20,
                                             compensator='corrected'))
    assert stable.samples_per_cycle is None and stable.stable_everywhere
    assert not stable.unstable_everywhere


def test_paper_claims_are_keyed_and_agree():
    rows = paper.claims()
    keys = [r['key'] for r in rows]
    assert len(set(keys)) == len(keys) == len(paper.CLAIMS)
    assert all(r['agrees'] for r in rows), [r['key'] for r in rows if not r['agrees']]
    table = paper.paper_table(rows)
    assert table.count('\n') == len(rows) + 1 and '| yes (10 %) |' in table


def test_measured_values_go_to_the_rows_of_their_case(monkeypatch, tmp_path):
    # a stand-in for the distributed runs: limit 100 + |M_Q|, crossing at 2 rad/s
    calls = []

    def fake(mq, comp, paper_value, out_dir):
        calls.append((mq, comp))
        return 100.0 - mq, 2.0, 3
    monkeypatch.setattr(paper, '_measure_limit', fake)
    rows = paper.claims()
    assert paper.add_measured(rows, str(tmp_path)) == 3 * len(calls)
    assert sorted(calls) == sorted({c.case for c in paper.CLAIMS if c.quantity == 'limit'})
    for r in rows:
        if r['quantity'] == 'limit':
            assert r['measured'] == 100.0 - r['mq']
        elif r['quantity'] == 'frequency':
            assert r['measured'] == 2.0
        elif r['quantity'] == 'frequency_ratio':                # wn = 1 for M_alpha = -1
            assert r['measured'] == pytest.approx(2.0)
        else:
            assert r['measured'] is None                        # bounds stay model-only
    assert 'model only' in paper.paper_table_measured(rows)


def test_exit_descriptions():
    assert describe_exit(None) == 'still running'
    assert describe_exit(-signal.SIGKILL) == 'killed by SIGKILL'
    assert describe_exit(exits.EXIT_OVERLOAD) == 'exit status 3 (overload)'
    assert describe_exit(exits.EXIT_SIGNAL) == 'exit status 130 (stopped by a signal)'
    assert describe_exit(exits.EXIT_DONE) == 'exit status 0'
    assert describe_exit(77) == 'exit status 77'


def test_a_failed_run_ends_a_measurement(monkeypatch, tmp_path):
    def sweep(base, grid, out_dir, **kw):
        return [{'n': n, 'stable': None, 'error': 'digital_computer killed by SIGKILL'}
                if n == grid[1] else {'n': n, 'stable': n > 13, 'dominant': None}
                for n in grid], 0.0
    monkeypatch.setattr(paper, 'run_sweep', sweep)
    with pytest.raises(ToolError, match='the run at .* samples/cycle failed: digital_computer'):
        paper._measure_limit(-1.0, 'linear', 13, str(tmp_path))


def test_loop_nodes_have_no_services_and_no_event_handlers(monkeypatch):
    # a run's nodes: nothing a run does not use in every wait of their executors
    from hybrid_common.ros import LoopNode
    from hybrid_tools.processes import DomainLock
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    ctx = Context()
    lock = DomainLock()
    rclpy.init(context=ctx, domain_id=lock.domain)
    try:
        node = LoopNode('loop_node_test', context=ctx)
        pub = node.create_publisher(JointState, 'loop_node_test_out', TOPIC_QOS[tp.STATE])
        sub = node.create_subscription(JointState, 'loop_node_test_in', lambda m: None,
                                       TOPIC_QOS[tp.STATE])
        assert list(node.services) == []
        assert pub.event_handlers == [] and sub.event_handlers == []
        assert node.get_parameter('start_type_description_service').value is False
        # a plain node has both, so the check above can fail
        plain = rclpy.create_node('plain_node_test', context=ctx)
        assert list(plain.services)
        assert plain.create_publisher(JointState, 'plain_out', 10).event_handlers
        node.destroy_node()
        plain.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        lock.release()


def test_a_node_stopped_past_the_gap_renews_its_subscriptions(monkeypatch):
    # the remedy for peers that dropped this participant during a stop and never match its
    # old readers again: after a gap of more than REMATCH_GAP between two turns of the watch
    # timer, every subscription is new (an attribute holding one holds its successor) and
    # the publishers' transient-local history reaches it again
    from hybrid_common import ros
    from hybrid_tools.processes import DomainLock
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    now = [1000.0]
    monkeypatch.setattr(ros, 'time', SimpleNamespace(monotonic=lambda: now[0]))
    ctx = Context()
    lock = DomainLock()
    rclpy.init(context=ctx, domain_id=lock.domain)
    try:
        node = ros.LoopNode('renew_test', context=ctx)
        got = []
        node.sub = node.create_subscription(type(pack(('a',), (0.0,), 0.0)), 'renew_test',
                                            lambda m: got.append(m.position[0]),
                                            ros.LOOP_QOS)
        first = node.sub
        node.watch_matches(period=0.01)
        pub = node.create_publisher(type(first.msg_type()), 'renew_test', ros.LOOP_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        for v in (1.0, 2.0, 3.0):
            pub.publish(pack(('a',), (v,), 0.0))

        def spin_until(n):
            for _ in range(500):
                ex.spin_once(timeout_sec=0.01)
                if len(got) >= n:
                    return
        spin_until(3)
        assert got == [1.0, 2.0, 3.0] and node.sub is first
        now[0] += ros.REMATCH_GAP / 2          # a slow turn: nothing renewed
        ex.spin_once(timeout_sec=0.05)
        assert node.sub is first
        now[0] += ros.REMATCH_GAP + 1.0        # a stop
        spin_until(6)
        assert node.sub is not first and node.sub in list(node.subscriptions)
        assert first not in list(node.subscriptions)
        assert got == [1.0, 2.0, 3.0] * 2      # the history again, for its receiver to drop
        ex.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        lock.release()
