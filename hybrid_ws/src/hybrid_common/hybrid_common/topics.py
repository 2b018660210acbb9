"""Topic names, types and message field layouts of the hybrid loop (no ROS import).

Loop values travel in ``sensor_msgs/msg/JointState``: ``name`` labels every entry of
``position``, so each message describes itself in Foxglove and in the analysis; ``seq`` is a
per-publisher counter from which a lost or reordered message is detected.
"""

STATE = '/plant/state'
APPLIED = '/plant/applied'
OUTPUT = '/computer/output'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
STATUS = '/run/status'
READY = '/recorder/ready'

TYPES = {
    STATE: 'sensor_msgs/msg/JointState',
    APPLIED: 'sensor_msgs/msg/JointState',
    OUTPUT: 'sensor_msgs/msg/JointState',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    STATUS: 'std_msgs/msg/String',
}

#: plant state: sampled-as-reported Q, alpha; held input u; applied moment; flags
STATE_FIELDS = ('t', 'Q', 'alpha', 'u', 'moment', 'seq', 'sample', 'overload', 'held_j')
#: one digital sample and its output: index j, output y, computed m, the sampled values used
OUTPUT_FIELDS = ('j', 'y', 'm', 'Q', 'alpha', 'u_now', 't_sample', 'seq')
#: the plant's acknowledgement of an output taking effect
APPLIED_FIELDS = ('j', 'y', 't_applied', 'seq')

DESCRIPTIONS = {
    STATE: 'plant state at a fine problem-time step (stamp = problem time)',
    APPLIED: 'the instant an output took effect in the plant (stamp = problem time)',
    OUTPUT: 'digital sample j and its output y (stamp = release problem time)',
    DIAGNOSTICS: 'realised timing (period, delay, overruns, stale samples), overload',
    CLOCK: 'simulated problem time (lockstep clock)',
    STATUS: 'run status JSON: started / done / overload, with final counters',
}
