"""
Topic names, types and message field layouts of the hybrid loop (no ROS import).

Loop values travel in ``sensor_msgs/msg/JointState``: ``name`` labels every entry of
``position``, so each message describes itself in Foxglove and in the analysis; ``seq`` is a
per-publisher counter from which a lost or reordered message is detected.
"""

from . import exits

#: ROS node names of a run's processes (each is also the executable's and the module's name)
PLANT = 'analog_plant'
COMPUTER = 'digital_computer'
RECORDER = 'hybrid_recorder'
GUARD = 'stability_guard'
LINK = 'link_emulator'

#: the processes of a run, in start order: ROS node name (= executable = module name), module
NODE_MODULES = ((RECORDER, 'hybrid_recorder.hybrid_recorder'),
                (GUARD, 'stability_guard.stability_guard'),
                (LINK, 'link_emulator.link_emulator'),
                (COMPUTER, 'digital_node.digital_computer'),
                (PLANT, 'analog_node.analog_plant'))
#: each node's role: its host (network namespace) with ``--hosts netns``, and the name
#: ``scripts/start-node ROLE`` takes on a machine of its own
ROLE = {PLANT: 'plant', COMPUTER: 'computer', RECORDER: 'recorder', GUARD: 'guard', LINK: 'link'}

STATE = '/plant/state'
#: lockstep: the plant's fine-step states in blocks, one block per sample interval (every row
#: a state in the ``/plant/state`` layout, ``name`` the layout once, ``position`` the rows one
#: after the other; a block ends at a sample state or before the plant waits for a peer).
#: The computer takes the sample rows; the recorder writes each row as its own ``/plant/state``
#: message, so a lockstep recording is the same as when every state travelled on its own.
STATE_BLOCK = '/plant/states'
#: the most states one block carries
BLOCK_ROWS = 256
#: wall runs: the plant sends the recorder a block of states about this often (wall seconds)
WALL_BLOCK_SECONDS = 0.01
APPLIED = '/plant/applied'
OUTPUT = '/computer/output'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
STATUS = '/run/status'
READY = '/recorder/ready'
#: the stability guard's verdict on every sample
GUARD_STATUS = '/guard/status'
#: an excited run: the excitation at each sample instant, as the computer used it
EXCITATION = '/excitation'
#: the recorder's running count of messages taken per topic (lockstep barrier; not recorded)
ACK = '/recorder/ack'
#: a writer a node makes anew after it was stopped past the DDS lease, carrying nothing: its
#: announcement makes the peers learn again every writer of the node (not recorded)
REMATCH = '/run/rematch'
#: where the link emulator republishes the topics it delays, and the direction of each (the
#: receiving node is remapped onto the delayed copy; the recorder keeps the original)
LINKED = {OUTPUT: '/link/computer/output', STATE: '/link/plant/state',
          STATE_BLOCK: '/link/plant/states'}
LINK_DIRECTION = {OUTPUT: 'to_plant', STATE: 'to_computer', STATE_BLOCK: 'to_computer'}
#: the node that receives each linked topic
LINK_RECEIVER = {OUTPUT: PLANT, STATE: COMPUTER, STATE_BLOCK: COMPUTER}

TYPES = {
    STATE: 'sensor_msgs/msg/JointState',
    APPLIED: 'sensor_msgs/msg/JointState',
    OUTPUT: 'sensor_msgs/msg/JointState',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    STATUS: 'std_msgs/msg/String',
    GUARD_STATUS: 'sensor_msgs/msg/JointState',
    EXCITATION: 'sensor_msgs/msg/JointState',
}

#: the pitch plant's state names (the layouts of every recording made before other plants)
PITCH_STATES = ('Q', 'alpha')
#: plant state: t, then the state as reported (one entry per named state of the plant; pitch:
#: Q, alpha), held input u, applied input ("moment"), flags
STATE_TAIL = ('u', 'moment', 'seq', 'sample', 'overload', 'held_j')
#: one digital sample and its output: index j, output y, computed m, the sampled state used
#: (one entry per state), the held input, the seq of the plant state it sampled (the plant's
#: lockstep window counts from it), the compensator that computed it (its index in
#: ``RunConfig.compensators``; 0: the configured one) and its design advance in use (Munroe
#: steps, or input compensation's lead in periods; 0 for a law without one), and how late its
#: frame started (problem seconds after its deadline; wall runs, 0 in lockstep)
OUTPUT_TAIL = ('u_now', 't_sample', 'seq', 'state_seq', 'compensator', 'advance', 'lateness')


def state_fields(states=PITCH_STATES):
    """Field layout of ``/plant/state`` for a plant with the named states."""
    return ('t',) + tuple(states) + STATE_TAIL


def output_fields(states=PITCH_STATES):
    """Field layout of ``/computer/output`` for a plant with the named states."""
    return ('j', 'y', 'm') + tuple(states) + OUTPUT_TAIL


STATE_FIELDS = state_fields()
OUTPUT_FIELDS = output_fields()
#: the plant's acknowledgement of an output taking effect
APPLIED_FIELDS = ('j', 'y', 't_applied', 'seq')
#: the guard's verdict on sample j: level 0 OK, 1 WARN, 2 ALARM; the model's largest |z| and
#: margin at the current gains and realised timing; the identified largest |z| and its fit
#: residual (-1 when the window could not be identified); the realised period and delay; the
#: compensator the verdict judged and the one a fallback switches to (-1: no switch)
GUARD_FIELDS = ('j', 't', 'level', 'mq', 'ma', 'period', 'delay', 'delay_spread',
                'predicted_radius', 'margin', 'identified_radius', 'residual', 'seq',
                'compensator', 'switch_to', 'advance', 'delay_se')
#: fields added to a layout later, and their value in recordings made before
FIELD_DEFAULTS = {'compensator': 0.0, 'switch_to': -1.0, 'advance': 0.0, 'delay_se': 0.0,
                  'lateness': 0.0}
#: the excitation g at sample j (problem time t), in its unit (the plant document's)
EXCITATION_FIELDS = ('j', 't', 'g', 'seq')
#: the recorder's acknowledgement: messages taken per loop topic
ACK_FIELDS = ('state', 'clock', 'output', 'applied')


def layouts(states=PITCH_STATES):
    """Return the JointState topics and their field layouts for a plant with the named states."""
    return {STATE: state_fields(states), OUTPUT: output_fields(states), APPLIED: APPLIED_FIELDS,
            GUARD_STATUS: GUARD_FIELDS, EXCITATION: EXCITATION_FIELDS}


def recorded_topics(run):
    """
    Return the topics a run's recording holds, in :data:`TYPES` order.

    ``/clock`` in lockstep only, ``/excitation`` in an excited run only.
    """
    return tuple(t for t in TYPES if (t != CLOCK or run.clock == 'lockstep') and
                 (t != EXCITATION or run.loop.excited))


#: the layouts of the pitch plant
LAYOUTS = layouts()

#: lockstep: the plant publishes at most this many states beyond the last one the recorder has
#: taken and beyond the last sample the computer has answered (below every loop queue depth,
#: so no queue can overflow whatever the load; more than the largest fine_steps, so that the
#: plant can always reach the next sample state)
LOCKSTEP_WINDOW = 2500
#: history depth of the loop topics (must exceed LOCKSTEP_WINDOW)
LOOP_DEPTH = 5000

#: ROS domain ids a user may name (the DDS port mapping's limit)
DOMAIN_RANGE = (0, 232)
#: the domain ids a supervisor takes for its runs, one per run on a machine
RUN_DOMAINS = range(1, 101)

#: environment variable by which a supervisor tells its node processes its pid
PARENT_ENV = 'HYBRID_PARENT_PID'

#: the plant's end-of-run states and the exit status that goes with each
PLANT_FINAL = {'done': exits.EXIT_DONE, 'overload': exits.EXIT_OVERLOAD,
               'guard_stop': exits.EXIT_GUARD_STOP}


def is_plant_final(status):
    """Tell whether ``status`` is the plant's end-of-run status (a :data:`PLANT_FINAL` state)."""
    return status.get('node', PLANT) == PLANT and status.get('state') in PLANT_FINAL


def is_computer_ready(status):
    """Tell whether ``status`` is the computer's word that it reads the states (wall clock)."""
    return status.get('node') == COMPUTER and status.get('state') == 'ready'


def is_computer_final(status):
    """Tell whether ``status`` is the computer's final report."""
    return status.get('node') == COMPUTER and status.get('state') == 'final'


def is_guard_final(status):
    """Tell whether ``status`` is the stability guard's final report."""
    return status.get('node') == GUARD and status.get('state') == 'final'


def sent_counts(plant_final, computer_final, clock, guard_final=None):
    """
    Messages each loop topic's publisher says it sent, from the final statuses.

    Any status may be None (not received, or no guard in the run); its topics are then
    left out.
    """
    sent = {}
    if guard_final is not None:
        sent[GUARD_STATUS] = guard_final.get('reports', 0)
    if plant_final is not None:
        sent[STATE] = plant_final.get('last_state_seq', -1) + 1
        sent[APPLIED] = plant_final.get('last_applied_seq', -1) + 1
        if clock == 'lockstep':
            # one /clock per sample instant (recordings made before: one per state)
            sent[CLOCK] = plant_final.get('clocks', sent[STATE])
    if computer_final is not None:
        sent[OUTPUT] = computer_final.get('outputs', 0)
        if 'excitations' in computer_final:
            sent[EXCITATION] = computer_final['excitations']
    return sent


#: ``header.frame_id`` of every loop JointState: its stamp is problem time, not wall time
FRAME_ID = 'problem_time'


def to_stamp(t):
    """(sec, nanosec) of a problem time in seconds (nanosec rounded, never 1e9)."""
    sec = int(t // 1)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def from_stamp(sec, nanosec):
    """Seconds of a (sec, nanosec) stamp."""
    return sec + nanosec * 1e-9
