"""Observables of a run, the analyses behind the seed's figures (host-side numpy; JAX
only for the contact forces).  Units: μm, pN, s.

  frame        per frame and over a run: surface/vertical cells, counts, P(n_z),
               radial densities, edge and core radius, kymograph, onset, expansion
               speed (Fig. 1, Supplementary Figs. 2, 16)
  forces       contact forces by jax.grad of S6, surface pressures, force chains
               (Supplementary Figs. 10, 12, Supplementary Video 3)
  events       tracks by id and reorientation events (Supplementary Figs. 5, 6)
  correlations pair separations, the rotated-copies null model, t_f, avalanches
               (Supplementary Figs. 8, 9)
  modes        softest modes of a frame's Hessian (Lanczos on HVPs) and the ranks of
               reorienting cells in them (docs/modes.md)
  run          a whole run file: `analyze_run` → `RunAnalysis`
  synthetic    frames and run files with known answers (the tests' data)

Every public name of these modules is re-exported here: ``from biofilm_jax import
analysis as A; A.analyze_run(path)``.
"""

from .correlations import (
    N_NULL_COPIES,
    avalanche_analysis,
    avalanches,
    exponential_scale,
    facilitation_time,
    joint_radial_distribution,
    null_avalanche_sizes,
    null_pair_separations,
    pair_separations,
)
from .events import (
    MAX_EVENT_FRAME_INTERVAL,
    REORIENT_NZ,
    FrameIntervalWarning,
    check_frame_interval,
    reorientation_events,
    track_table,
)
from .forces import (
    cell_contact_forces,
    contact_pairs,
    footprint_perimeter,
    force_chains,
    pair_contact_forces,
    pressure_radius_distribution,
)
from .frame import (
    ONSET_FRACTION,
    VERTICAL_NZ,
    colony_centre,
    core_radius,
    edge_radius,
    expansion_speed,
    frame_arrays,
    frame_counts,
    n_born,
    onset_time,
    pnz_histogram,
    radial_densities,
    surface_cells,
    vertical_cells,
    vertical_kymograph,
)
from .modes import (
    MODE_DOFS,
    RANKINGS,
    dense_hessian,
    event_mode_ranks,
    frame_problem,
    hessian_vector_product,
    lanczos_lowest,
    mode_weights,
    rank_summary,
    softest_modes,
)
from .run import RunAnalysis, analyze_run, open_run, params_from_config

__all__ = [
    # frame
    "VERTICAL_NZ", "ONSET_FRACTION", "frame_arrays", "surface_cells", "vertical_cells",
    "colony_centre", "frame_counts", "n_born", "pnz_histogram", "radial_densities",
    "edge_radius", "core_radius", "vertical_kymograph", "onset_time", "expansion_speed",
    # forces
    "footprint_perimeter", "contact_pairs", "pair_contact_forces", "cell_contact_forces",
    "pressure_radius_distribution", "force_chains",
    # events
    "REORIENT_NZ", "MAX_EVENT_FRAME_INTERVAL", "FrameIntervalWarning", "track_table",
    "check_frame_interval", "reorientation_events",
    # correlations
    "N_NULL_COPIES", "pair_separations", "null_pair_separations", "joint_radial_distribution",
    "facilitation_time", "avalanches", "null_avalanche_sizes", "exponential_scale",
    "avalanche_analysis",
    # modes
    "MODE_DOFS", "RANKINGS", "frame_problem", "hessian_vector_product", "dense_hessian",
    "lanczos_lowest", "mode_weights", "softest_modes", "event_mode_ranks", "rank_summary",
    # run
    "open_run", "params_from_config", "RunAnalysis", "analyze_run",
]
