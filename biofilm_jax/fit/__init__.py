"""Gradient fits of model parameters to the verticalization onset (issue 13).

* `onset` — the hard onset and the smooth one used by the fit (soft vertical
  fraction, interpolated crossing);
* `gradients` — `Ensemble`: a fixed set of seeds (common random numbers) run with all
  pairs, its onsets and forward-mode tangents;
* `estimators` — slopes of the ensemble-mean onset: pathwise (jvp), smoothed
  (antithetic ES), finite differences;
* `optimize` — `fit_onset`, the optax loop.

A layer beside `analysis`: imports sim, models, physics, analysis and the top level.
"""

from .estimators import Estimate, finite_difference, pathwise, smoothed, weighted_slope
from .gradients import FITTABLE, Ensemble, EnsembleRuns, FitError
from .onset import SOFT_WIDTH, hard_onset, hard_vertical_fraction, smooth_onset, soft_vertical_fraction
from .optimize import FitResult, check_target, fit_onset

__all__ = ["Ensemble", "EnsembleRuns", "FitError", "FITTABLE", "Estimate", "pathwise", "smoothed",
           "finite_difference", "weighted_slope", "FitResult", "fit_onset", "check_target", "SOFT_WIDTH", "smooth_onset",
           "hard_onset", "soft_vertical_fraction", "hard_vertical_fraction"]
