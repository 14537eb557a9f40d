r"""Single-cell instabilities from the simulator's own energy (seed S27–S42).

Two models of the seed ("Supplementary Figures 3 and 4: Models for cell
instabilities") are built on `biofilm_jax.physics.surface.surface_energy` (for one
cell, the whole of `biofilm_jax.physics.energy.total_energy`) — the function the
simulator integrates, never a re-derivation — and the mobility of
`biofilm_jax.physics.mobility.friction_coefficients`.  Hessians come from
``jax.hessian``, forces from ``jax.grad``, the dynamics from the simulator's
`sim.integrate.euler_step`.  Units μm, pN, s; energies pN·μm, pressures (forces
per length of perimeter) pN/μm, torques pN·μm.  The findings (choices, errata of
the printed closed forms, the default table) are in docs/stability.md.

Modules (everything public is re-exported here):

  cell      one cell's state (z, θ), its energy E_s (S12) and rest state (S13)
  piston    compression (piston) model S27–S37: W_p, Hessians, D of S35, p_t, p_z,
            the tilted branch and the tip-over pressure p_tip
  peeling   peeling model S38–S42: b3, τ_t, restoring torques, peel thresholds
  closed    the closed forms S13, S36, S37, S40, S42, as printed and corrected
  table     everything for one length (`thresholds`), a batch of lengths
            (`threshold_table`) and report rows (`stability_rows`)
  dynamics  the thresholds checked in the simulator's dynamics (S17)
  search    the bisection and first-maximum searches the models share
  line      a compressed line of M cells (S18–S22): F_c, mode number, participation
            ratio of the critical mode, the hinge closed forms, the S18 rod (docs/modes.md)
"""

from .cell import cell_state, equilibrium_height, rest_height, surface_energy_zt
from .closed import (
    b3_S40,
    b3_S40_printed,
    closed_forms,
    p_t_S36,
    p_t_S36_printed,
    p_t_S37,
    p_t_S37_printed,
    p_z_closed,
    tau_t_closed,
    tau_t_S42,
)
from .dynamics import simulate_piston, simulate_torque
from .line import (
    LINE_BLOCKS,
    block_lowest,
    closed_thresholds,
    critical_force,
    euler_closed,
    euler_critical_force,
    line_derivatives,
    line_energy,
    line_equilibrium,
    line_hessian,
    line_scan,
    mode_number,
    participation_ratio,
)
from .peeling import (
    b3,
    equilibrium_angle,
    peel_threshold_fixed,
    peel_threshold_free,
    restoring_torque_fixed,
    restoring_torque_free,
    tau_t_linear,
)
from .piston import (
    branch_angle,
    branch_pressure,
    mobility_zt,
    piston_energy,
    piston_hessians,
    piston_thresholds,
    piston_work,
    stiffness_eigenvalues,
    stiffness_matrix,
    tip_pressure,
)
from .table import ROW_KEYS, THRESHOLD_KEYS, stability_rows, threshold_table, thresholds

__all__ = [
    # state and energy
    "cell_state",
    "surface_energy_zt",
    "equilibrium_height",
    "rest_height",
    # compression (piston) model, S27–S37
    "piston_work",
    "piston_energy",
    "piston_hessians",
    "mobility_zt",
    "stiffness_matrix",
    "stiffness_eigenvalues",
    "piston_thresholds",
    "branch_pressure",
    "tip_pressure",
    "branch_angle",
    # peeling model, S38–S42
    "b3",
    "tau_t_linear",
    "restoring_torque_fixed",
    "restoring_torque_free",
    "peel_threshold_fixed",
    "peel_threshold_free",
    "equilibrium_angle",
    # everything for one length, a batch, report rows
    "thresholds",
    "threshold_table",
    "stability_rows",
    "THRESHOLD_KEYS",
    "ROW_KEYS",
    # closed forms, as printed and corrected (δ0 of S13: params.delta0_from_sigma0)
    "b3_S40_printed",
    "b3_S40",
    "p_t_S36_printed",
    "p_t_S36",
    "p_z_closed",
    "p_t_S37_printed",
    "p_t_S37",
    "tau_t_S42",
    "tau_t_closed",
    "closed_forms",
    # dynamics in the simulator
    "simulate_piston",
    "simulate_torque",
    # a compressed line of cells, S18–S22 (docs/modes.md)
    "LINE_BLOCKS",
    "line_energy",
    "line_equilibrium",
    "line_derivatives",
    "line_hessian",
    "block_lowest",
    "critical_force",
    "closed_thresholds",
    "line_scan",
    "mode_number",
    "participation_ratio",
    "euler_critical_force",
    "euler_closed",
]
