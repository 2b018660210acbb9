"""
The compensator tables of the tests, in one home.

``tests/unit/test_cases.py`` checks that each covers every kind of
``compensators.compensator.KINDS``, so a new kind cannot be left out of them.

Each row pairs a law with the delay (tau/T) it is tested at, and where a table needs it the
samples per cycle; ``None`` for tau: the law's own (ideal has no delay).
"""

#: the exact loop model against a fine-step integration (``unit/test_loop_model.py``)
LOOP_LAWS = ['ideal', 'delay', 'linear', 'quadratic', 'munroe:taps=4,degree=2',
             'coeffs:1.8,-0.8', 'miura-iwata', 'foh', 'input', 'corrected:mq=-0.6,ma=-0.7']
#: scheduled gains, offline and in lockstep runs (``test_schedule.py``, ``test_schedule_runs.py``)
SCHEDULED = [('ideal', None), ('delay', 1.0), ('linear', 1.0), ('quadratic', 0.4),
             ('munroe:taps=4,degree=2', 2.3), ('coeffs:1.8,-0.8', 1.0), ('miura-iwata', 1.0),
             ('foh', 0.5), ('input', 1.0), ('corrected', 1.0), ('corrected:mq=-0.6', 1.5)]
#: lockstep runs against the reference simulation (``integration/test_distributed.py``)
LOCKSTEP = [('ideal', None), ('delay', 1.0), ('linear', 1.0), ('quadratic', 0.4),
            ('munroe:taps=4,degree=2', 2.3), ('coeffs:1.8,-0.8', 1.0), ('miura-iwata', 1.0),
            ('foh', 0.5), ('input', 1.0), ('corrected:mq=-0.6,ma=-0.7', 1.5)]
#: recordings analysed, with their samples per cycle (``integration/test_analysis.py``)
ANALYSED = [('ideal', None, 12.0), ('delay', 1.0, 40.0), ('linear', 1.0, 20.0),
            ('quadratic', 0.4, 30.0), ('munroe:taps=4,degree=2', 1.0, 60.0),
            ('coeffs:1.8,-0.8', 1.0, 20.0), ('miura-iwata', 1.0, 20.0), ('foh', 0.5, 20.0),
            ('input', 1.0, 20.0), ('corrected:mq=-0.6,ma=-0.7', 1.5, 10.0)]
#: the guard's judgement, offline and in runs (``test_guard.py``, ``test_guard_node.py``)
GUARDED = [('delay', 1.0), ('linear', 1.0), ('quadratic', 1.0), ('miura-iwata', 1.0),
           ('foh', 1.0), ('input', 1.0), ('munroe:taps=4,degree=2', 2.0),
           ('corrected:mq=0,ma=-0.5', 1.0)]

#: every table, by name (for the coverage check)
TABLES = {'LOOP_LAWS': LOOP_LAWS, 'SCHEDULED': SCHEDULED, 'LOCKSTEP': LOCKSTEP,
          'ANALYSED': ANALYSED, 'GUARDED': GUARDED}


def specs(table):
    """Return the compensator texts of a table."""
    return [row if isinstance(row, str) else row[0] for row in table]
