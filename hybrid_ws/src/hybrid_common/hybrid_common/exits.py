"""
Exit statuses: of the node processes and of the ``hybrid`` command, one table (no ROS).

A node's bad parameter and the command line's bad input are the same status (2), a signal and
Ctrl-C the same (130); the node-only statuses 3-5 tell the supervisor how a run ended.
"""

__all__ = ['EXIT_BAD_PARAM', 'EXIT_DONE', 'EXIT_FAILED', 'EXIT_GUARD_STOP', 'EXIT_INTERRUPTED',
           'EXIT_MEANING', 'EXIT_OVERLOAD', 'EXIT_PEER', 'EXIT_SIGNAL', 'EXIT_USAGE']

#: the run (or the command) completed
EXIT_DONE = 0
#: something that started failed (a node, a run, a damaged recording)
EXIT_FAILED = 1
#: bad input: a command's usage or a node's parameter; nothing ran
EXIT_USAGE = 2
EXIT_BAD_PARAM = EXIT_USAGE
#: the plant ended the run on overload (the state left the configured bound)
EXIT_OVERLOAD = 3
#: a node's peer did not answer in time
EXIT_PEER = 4
#: the stability guard stopped the run (policy ``stop``)
EXIT_GUARD_STOP = 5
#: stopped by a signal (SIGINT, SIGTERM): a node's normal end under a supervisor, Ctrl-C
EXIT_SIGNAL = 130
EXIT_INTERRUPTED = EXIT_SIGNAL

#: how a supervisor names a node's exit status
EXIT_MEANING = {EXIT_DONE: 'run complete', EXIT_FAILED: 'failed', EXIT_BAD_PARAM: 'bad parameter',
                EXIT_OVERLOAD: 'overload', EXIT_PEER: 'peer not responding',
                EXIT_GUARD_STOP: 'stopped by the stability guard',
                EXIT_SIGNAL: 'stopped by a signal'}
