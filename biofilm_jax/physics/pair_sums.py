"""The contact terms of one step — forces of S6 and the stiffness blocks — in one pass.

One step of the implicit schemes needs, for every listed pair, the contact forces of S6
(``jax.grad`` of `energy.contact_energy`), the Gauss–Newton moments of
`stiffness.contact_gn_sums` and the near-parallel kink term of
`stiffness.contact_kink_sums`.  Each is a per-entry (element-wise) computation followed
by a sum per cell: a scatter-add over the pair's two ends.  `contact_terms` gathers the
pairs once and evaluates all three on the gathered columns.

The forces are ``jax.grad`` of the same pair energy (`energy.pair_energy_cols`), taken
with respect to the gathered *columns* rather than through the gather of the state's
rows: the chain rule through the gather is then written out — the same scatter-adds
of the two ends' cotangents, in the same order, that ``jax.grad`` of
`energy.contact_energy` makes.  The difference is in what XLA:CPU fuses: the
transpose of slicing rows into columns is a pad and a sum of six pads per end, and
XLA fused the whole backward pass of the pair energy into that sum once for each of
its six entries.  Taken per column and stacked, the forces of 5,120 listed entries
took 0.26 ms against 0.37 (both jitted in one process, the 1,000-cell scene of
docs/performance.md, "twelfth session").  The default run's results are the same bit for
bit; the tests hold the two to round-off (tests/physics/test_pair_sums.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .energy import closest_cols, gather_prepared, masked_energies_cols, prepared_rows, row_args
from .stiffness import gn_entry_weights, gn_moments, kink_entry_weights, kink_order, kink_outer_products, summed_blocks

__all__ = ["contact_terms"]


def contact_terms(r, n, l, alive, params, pairs, stiffness: bool = True, kink: bool = True):
    """The contact forces of S6 and (``stiffness``) the contact stiffness blocks, per cell.

    Args:
      r, n: (N, 3); l: (N,) μm; alive: (N,) bool; params: `Params`;
      pairs: (2, P) int, each unordered pair once, padding = N (a contact list, a jax-md
        list or `energy.all_pairs`); kink: add the kink term (the stepper's default).

    Returns:
      (∂E_c/∂r, ∂E_c/∂n, S): the gradient of `energy.contact_energy` (N, 3) each, pN and
      pN·μm, and S (N, 3, 6) = `stiffness.contact_gn_sums` (with ``kink``), or None
      without ``stiffness``.
    """
    N = r.shape[0]
    prep = prepared_rows(r, n, l, alive)
    valid, (ic, jc), (a, b), (la, lb) = gather_prepared(prep, pairs)
    args = row_args(a, la, b, lb)
    closest = closest_cols(args)  # `energy.pair_closest`

    def energy(ca, cb):  # `energy.contact_energy` on the gathered columns
        return jnp.sum(masked_energies_cols(valid, (ca[:3], ca[3:], la, cb[:3], cb[3:], lb), params, closest))

    ga, gb = jax.grad(energy, argnums=(0, 1))(args[0] + args[1], args[3] + args[4])
    # the transpose of the rows' two gathers, then of `prepared_rows`' safe values
    zero = jnp.zeros((N, 6), r.dtype)
    ct = zero.at[ic].add(jnp.stack(ga, -1)) + zero.at[jc].add(jnp.stack(gb, -1))
    ct = jnp.where(prep[3][:, None], ct, 0.0)
    if not stiffness:
        return ct[:, :3], ct[:, 3:], None
    gn_ends = (ic, jc) + gn_moments(*gn_entry_weights(valid, args, params, closest))
    kink_ends = None
    if kink:
        kvalid, (kic, kjc), (ka, kb), (kla, klb) = gather_prepared(prep, kink_order(pairs))
        kink_ends = (kic, kjc) + kink_outer_products(*kink_entry_weights(kvalid, row_args(ka, kla, kb, klb), params))
    return ct[:, :3], ct[:, 3:], summed_blocks(N, r.dtype, gn_ends, kink_ends)
