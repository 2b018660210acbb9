"""
The ``hybrid`` subcommands, one module per group; each module has ``register(sub)``.

``model`` (exact analysis, no ROS: roots, limit, bound, locus, filter, compare, paper),
``runs`` (distributed runs: run, sweep) and ``recordings`` (analyze, replay).
"""

from . import model, recordings, runs

#: the command groups in the order of ``hybrid --help``
GROUPS = (model, runs, recordings)

__all__ = ['GROUPS']
