"""biofilm_jax: a differentiable JAX simulator of verticalizing bacterial biofilms.

The agent-based model of Beroz et al., "Verticalization of bacterial
biofilms", Nature Physics 14, 954 (2018), Supplementary Information
(equations S1–S17).  Units: μm, pN, s.

Subpackages, one per layer (each imports only the layers below it):
  physics/   S1–S17 as pure jax.numpy: geometry, surface, energy (S16; forces by
             jax.grad), mobility (S15, S17), growth (S2–S5), stiffness, safe
  sim/       the colony simulator: state, schemes (Euler, SemiImplicit, Adaptive),
             colony (the jitted step), contacts, neighbors (jax-md), integrate
             (relaxation of a few cells), loops, run (host driver), checkpoint, bench,
             batch (a batch of colonies in one program), sweep (its host driver)
  models/    stability (S18–S42) and continuum (S43–S98), from the same physics
  analysis/  observables of runs: P(n_z), densities, pressures, events, avalanches
  viz/       pictures, movies and plots
  cli/       the ``biofilm-jax`` command, one module per command group
Top level: params (the parameter pytree and the seed's numbers), config (TOML with
units), io (HDF5 run files), errors (BiofilmError and the typed errors under it).
The names below are the public API; equations and their tests: docs/equations.md.
"""

from .config import ModelConfig, load_config, parse_config, validate_params
from .errors import (
    BiofilmError,
    ConfigError,
    ContinuumError,
    NonFiniteStateError,
    RunFileError,
    SimulationError,
    StepTooLargeError,
)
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
from .sim.integrate import check_finite, euler_step, rates, relax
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
from .sim.colony import SimCarry, StepOptions, new_carry, simulate_dense
from .sim.schemes import Adaptive, Euler, Scheme, SemiImplicit
from .io import RunFile, RunWriter
from .sim.run import Run, RunResult, resume, simulate
from .sim.sweep import BatchResult, Member, simulate_batch, sweep_members
