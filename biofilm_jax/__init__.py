"""biofilm_jax: a differentiable JAX simulator of verticalizing bacterial biofilms.

The agent-based model of Beroz et al., "Verticalization of bacterial
biofilms", Nature Physics 14, 954 (2018), Supplementary Information
(equations S1–S17).  Units: μm, pN, s.

Modules, one per piece of physics:
  params     parameters (frozen pytree) and the S5 / S13 conversions
  geometry   closest points of centre-line segments
  surface    cell–surface repulsion and adhesion S7–S11 (exact integrals)
  energy     total energy S16, forces and torques by jax.grad
  mobility   friction from the dissipation S15, constrained velocities S17
  growth     exponential growth S2–S4 and division
  integrate  overdamped stepping with |n| = 1, NaN/Inf guard (single cells)
  stiffness  per-cell stiffness blocks for the semi-implicit step
  colony     the jitted colony step (mechanics, removal, growth, division)
  neighbors  jax-md neighbour lists with parked empty slots
  contacts   the contact list pruned from them, kept valid inside jit
  stability  single-cell thresholds p_t, τ_t (S27–S42) from the same energy
  continuum  the two-fluid continuum model (S43–S98)
Host side: config (TOML with units), run (chunks, capacity growth, files),
io (HDF5 run files), render (pictures, movies), bench, cli.
"""

from .config import ConfigError, ModelConfig, load_config, parse_config, validate_params
from .physics.energy import (
    all_pairs,
    generalized_forces,
    pair_energies,
    pair_energy,
    pair_overlap,
    torques,
    total_energy,
)
from .physics.geometry import closest_parameters, segment_distance_vector
from .physics.growth import alpha_for_ids, daughter_positions, grow_length, time_to_length
from .sim.integrate import NonFiniteStateError, check_finite, euler_step, rates, relax
from .physics.mobility import advance_orientation, friction_coefficients, velocities
from .params import (
    Params,
    alpha_from_t_double,
    default_params,
    delta0_from_sigma0,
    effective_modulus,
    seed_defaults,
    sigma0_from_delta0,
    t_double_from_alpha,
)
from .sim.state import CellState, make_state
from .physics.surface import area_moments, contact_integrals, surface_energy, surface_energy_terms

__version__ = "0.1.0"
from .sim.colony import StepOptions, simulate_dense
from .io import RunFile, RunWriter
from .sim.run import RunResult, StepTooLargeError, resume, simulate
