"""The agent-based model's physics, S1–S17: pure jax.numpy functions, no host code.

  safe       NaN-safe sqrt, division, norm (mask before the op: finite gradients)
  vec        3-vectors as triples of columns (the per-pair math of the step, fused on XLA:CPU)
  geometry   closest points of centre-line segments
  surface    cell–surface repulsion and adhesion S7–S11 (exact integrals)
  energy     total energy S16; forces and torques by jax.grad
  mobility   friction from the dissipation S15, constrained velocities S17
  growth     exponential growth S2–S4 and division
  stiffness  per-cell stiffness blocks for the implicit steps
  fusion     fusion boundaries: long expressions computed once on XLA:CPU, not per consumer
  pair_sums  the contact forces and stiffness sums of one step, from one gather of the pairs
"""
