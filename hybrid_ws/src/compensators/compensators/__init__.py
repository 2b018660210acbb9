"""
Numeric core of the hybrid-loop workspace (numpy only, no ROS).

Modules
-------
params   The one table of run parameters: names, defaults, ranges, descriptions.
design   Munroe predictor design and filter frequency response.
config   Validated loop and run configuration, compensator names.
loop     Exact discrete closed-loop model (loop matrix, eigenvalues).
rates    The loop over sample rates: roots, loci, stability limit, accuracy bound.
sim      Plant and computer step objects, reference sampled simulation, ideal solution.

"""

from . import _blas  # noqa: F401  (first: before numpy is loaded)
from .config import Compensator, ConfigError, LoopConfig, parse_compensator, RunConfig
from .design import frequency_response, munroe, noise_gain, nyquist_gain
from .loop import loop_matrix, loop_model
from .rates import (accuracy_bound, AccuracyBound, locus, Roots, roots, stability_limit,
                    StabilityLimit, unstable_bands)

__all__ = ['AccuracyBound', 'accuracy_bound', 'Compensator', 'ConfigError', 'frequency_response',
           'locus', 'loop_matrix', 'loop_model', 'LoopConfig', 'munroe', 'noise_gain',
           'nyquist_gain', 'parse_compensator', 'Roots', 'roots', 'RunConfig', 'stability_limit',
           'StabilityLimit', 'unstable_bands']

__version__ = '0.1.0'
