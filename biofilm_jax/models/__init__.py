"""Stand-alone models built on the same physics.

  stability  single-cell thresholds p_t, τ_t (S18–S42) from the colony's energy
  continuum  the two-fluid continuum model (S43–S98)
"""
