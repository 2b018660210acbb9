"""
Errors that the command line reports as one line (never a traceback).

``UsageError`` exits with status 2, every ``ToolError`` with status 1
(:data:`EXIT_USAGE`, :data:`EXIT_FAILED`).
"""

__all__ = ['EXIT_FAILED', 'EXIT_INTERRUPTED', 'EXIT_USAGE', 'RunFailed', 'RunIncomplete',
           'ToolError', 'UsageError']

#: exit status of the ``hybrid`` command for bad input
EXIT_USAGE = 2
#: exit status for something that started and failed
EXIT_FAILED = 1
#: exit status after Ctrl-C
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad command-line input: exit status 2."""


class ToolError(Exception):
    """Something that started failed (a run, a damaged recording): exit status 1."""


class RunFailed(ToolError):
    """A node died, stalled or the run is incomplete; the message says which and how."""


class RunIncomplete(RunFailed):
    """The run ended but the recording or the outputs are short of what was sent."""
