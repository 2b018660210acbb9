"""
Errors that the command line reports as one line (never a traceback).

``UsageError`` exits with status 2, every ``ToolError`` with status 1
(``EXIT_USAGE``, ``EXIT_FAILED``; the statuses live in :mod:`hybrid_common.exits`).
"""

__all__ = ['RunFailed', 'RunIncomplete', 'ToolError', 'UsageError']


class UsageError(Exception):
    """Bad command-line input: exit status 2."""


class ToolError(Exception):
    """Something that started failed (a run, a damaged recording): exit status 1."""


class RunFailed(ToolError):
    """A node died, stalled or the run is incomplete; the message says which and how."""


class RunIncomplete(RunFailed):
    """The run ended but the recording or the outputs are short of what was sent."""
