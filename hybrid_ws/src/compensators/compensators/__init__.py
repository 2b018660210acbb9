"""Numeric core of the hybrid-loop workspace (numpy only, no ROS).

Modules
-------
design   Munroe predictor design and filter frequency response.
config   Validated loop configuration and compensator names.
loop     Exact discrete closed-loop model (loop matrix, roots).
sweep    Vectorised root loci, stability limit and accuracy bound.
sim      Plant and computer step objects, reference sampled simulation, ideal solution.
"""

from .config import ConfigError, Compensator, LoopConfig, RunConfig, parse_compensator  # noqa: F401
from .design import frequency_response, munroe, noise_gain, nyquist_gain  # noqa: F401
from .loop import loop_matrix, loop_model, roots  # noqa: F401
from .sweep import accuracy_bound, locus, stability_limit  # noqa: F401

__version__ = '0.1.0'
