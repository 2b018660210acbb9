"""
The ``hybrid`` subcommands, one module per group; each module has ``register(sub)``.

``model`` (exact analysis, no ROS: roots, limit, bound, locus, filter, compare, paper),
``design`` (no ROS: atlas, advise, export), ``plant`` (plant show),
``runs`` (distributed runs: run, sweep), ``scenarios`` (scenario) and ``recordings``
(analyze, replay).
"""

from . import design, model, plant, recordings, runs, scenarios

#: the command groups in the order of ``hybrid --help``
GROUPS = (model, design, plant, runs, scenarios, recordings)

__all__ = ['GROUPS']
