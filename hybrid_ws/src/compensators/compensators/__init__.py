"""
Numeric core of the hybrid-loop workspace (numpy and scipy only, no ROS).

Modules
-------
_blas        One BLAS thread per process unless the user chose (imported first).
params       The one table of run parameters: names, defaults, ranges, descriptions.
validate     ConfigError and the checks every configuration value passes.
schedule     Gain schedules, piecewise linear in problem time.
excite       Excitations (chirp, sine, record, synthetic): a known signal that drives the loop.
benchmark    The virtual RTHS benchmark (Silva et al. 2020) as a plant document.
criteria     The RTHS benchmark's evaluation criteria J1-J9.
ats          The adaptive time series (ATS) compensator's fit.
plant        Plant documents (PlantSpec) and their presets; a Plant at one choice.
design       Munroe predictor design and filter frequency response.
compensator  Compensator names, their grammar and where each kind acts.
loopconfig   LoopConfig: one validated loop (plant, period, delay, compensator).
link         The link faults a run may ask for (LinkFaults).
runconfig    RunConfig and GuardPolicy: one run (loop, clock, length, guard, hosts).
linalg       Matrix exponential and the small dense helpers the models share.
loop         Exact discrete closed-loop model of any plant (loop matrix, eigenvalues).
search       Bisection, the one way a crossing is narrowed.
rates        The loop over sample rates: roots, loci, limit, bands, bound, delay margin.
identify     Matrix-pencil identification of modes from sampled signals.
sim          Plant and computer step objects, reference simulation, ideal solution.
guard        The stability guard's judgement, its fallback choice, simulate_guarded.
atlas        Atlas points over a plant parameter and the advisor.
export       The sampled loop as discrete state space (python-control source, JSON).

"""

from . import _blas  # noqa: F401  (first: before numpy is loaded)
from .compensator import Compensator, parse_compensator
from .design import frequency_response, munroe, noise_gain, nyquist_gain
from .loop import loop_matrix, loop_model
from .loopconfig import LoopConfig
from .rates import (accuracy_bound, AccuracyBound, locus, Roots, roots, stability_limit,
                    StabilityLimit, unstable_bands)
from .runconfig import RunConfig
from .validate import ConfigError

__all__ = ['AccuracyBound', 'accuracy_bound', 'Compensator', 'ConfigError', 'frequency_response',
           'locus', 'loop_matrix', 'loop_model', 'LoopConfig', 'munroe', 'noise_gain',
           'nyquist_gain', 'parse_compensator', 'Roots', 'roots', 'RunConfig', 'stability_limit',
           'StabilityLimit', 'unstable_bands']

__version__ = '0.1.0'
