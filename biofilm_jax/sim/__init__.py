"""The colony simulator: state, the jitted colony step, contacts and neighbour
lists, single-cell relaxation, the host driver (chunks, capacity, files) and the
step benchmark.

  state      CellState: fixed-capacity masked arrays
  integrate  overdamped stepping of a few cells, |n| = 1, NaN/Inf guard
  colony     the jitted colony step (mechanics, removal, growth, division)
  neighbors  jax-md neighbour lists with parked empty slots
  contacts   the contact list pruned from them, kept valid inside jit
  run        the host driver: chunks, capacity growth, frames, checkpoints
  capacity   the capacity buckets of a run's cell slots
  ahead      the next capacity's chunk compiled in the background, and when
  compiler   the XLA options of the chunk programs
  bench      timing of the colony step
"""
