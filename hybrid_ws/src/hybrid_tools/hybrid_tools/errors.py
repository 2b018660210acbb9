"""Errors that the command line reports as one line (never a traceback)."""


class UsageError(Exception):
    """Bad command-line input: exit status 2."""


class ToolError(Exception):
    """Something that started failed (a run, a damaged recording): exit status 1."""
