"""Per-cell stiffness blocks for the linearly implicit (block-Jacobi) step.

The stiff modes of the model are per cell: a cell's height and tilt on the
surface (relaxation time η0/(3E0) = 22.5 ms at η0 = 20 Pa·s and the seed's
E0 = Y/(2 − 2ν²) = 296 Pa, Y = 450 Pa, ν = 0.49: at rest on the surface, S8–S13
give a vertical stiffness 3E0ℓ against the drag η0ℓ of S15), and in full 3D the
motion of a cell against its own contacts through the weak ambient drag.
The semi-implicit scheme of `integrate` solves, per cell,

    (M_i/dt + D_i) Δq_i = f_i,   with n_i·Δn_i = 0,

where M_i is the friction of S15 and D_i ≈ ∂²E/∂q_i² is a positive
semi-definite approximation of the *diagonal block* of the Hessian of S16:

* surface part: the exact 2×2 Hessian of E_s,i in (z, n_z) (E_s depends on n
  only through n_z), by ``jax.hessian`` of the simulator's own
  `surface.surface_energy`, clipped to its positive part;
* contacts: the Gauss–Newton term φ''(δ) ∇δ ∇δᵀ of each pair energy
  φ(δ) = E0 R^{1/2} δ^{5/2}, with ∇_{r_i}δ = −ê, ∇_{n_i}δ = −s_i ê (ê the unit
  separation, s_i the arc position of the closest point);
* the curvature of the constraint |n| = 1: +max(n·G, 0) on the tangent plane;
* the kink of near-parallel contacts (`contact_kink_sums`): a secant stiffness
  φ'(δ) g gᵀ/|h| on the n–n block, without which vertical neighbours chatter.

D only sets the stability of the step: the forces on the right-hand side are
the exact ``jax.grad`` forces, so the scheme is consistent (first order) for
any D; because D is PSD and contains each contact's full diagonal weight, the
contact network is treated like a graph Laplacian preconditioned by its
degree, which keeps the step stable far beyond the explicit limit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .fusion import boundary
from .energy import gather_pair_cols
from .geometry import closest_separation_cols, overlap_end_parameters_cols
from .safe import safe_div, safe_sqrt
from .surface import surface_energy
from .vec import dot

__all__ = ["surface_hessian_zn", "surface_forces_and_hessian", "surface_forces_and_raw_hessian", "contact_gn_weights", "contact_gn_blocks", "contact_gn_sums",
           "contact_kink_sums", "kink_weights", "packed_stiffness", "psd_2x2",
           "gn_entry_weights", "gn_moments", "kink_order", "kink_entry_weights", "kink_outer_products",
           "summed_blocks"]

#: sin² of the angle between two cells beyond which no kink stiffness is added (30°).
KINK_WINDOW_SIN2 = 0.25
#: Floor of |h| (in units of R) in the kink's secant stiffness φ'(δ) g gᵀ/|h|.
KINK_FLOOR_R = 1e-3


def psd_2x2(a, b, c):
    """Positive part of the symmetric 2×2 [[a, b], [b, c]] (batched), as (a', b', c').

    The eigen-decomposition with negative eigenvalues set to 0 (the PSD
    clipping of the surface Hessian of S8–S11).  Shapes: a, b, c (N,) (any
    common shape), any units; returns three arrays of that shape and unit.
    Differentiable everywhere (`safe` square roots), also for a zero matrix."""
    tr = 0.5 * (a + c)
    disc = safe_sqrt(0.25 * (a - c) ** 2 + b * b)
    l1, l2 = tr + disc, tr - disc  # l1 ≥ l2
    # eigenvector of l1: (b, l1 − a) or (l1 − c, b); pick the better conditioned
    v1x = jnp.where(a >= c, l1 - c, b)
    v1y = jnp.where(a >= c, b, l1 - a)
    nv = safe_sqrt(v1x * v1x + v1y * v1y)
    v1x = safe_div(v1x, nv, fill=1.0)  # a zero matrix: v1 = (1, 0)
    v1y = safe_div(v1y, nv)
    v2x, v2y = -v1y, v1x
    l1p, l2p = jnp.maximum(l1, 0.0), jnp.maximum(l2, 0.0)
    return (l1p * v1x * v1x + l2p * v2x * v2x,
            l1p * v1x * v1y + l2p * v2x * v2y,
            l1p * v1y * v1y + l2p * v2y * v2y)


def _surface_zn_energy(params):
    def e(zn, ri, ni, li):
        rr = ri.at[2].set(zn[0])[None]
        nn = ni.at[2].set(zn[1])[None]
        return surface_energy(rr, nn, li[None], params)[0]
    return e


def surface_hessian_zn(r, n, l, params):
    """Hessian of E_s,i (S12: S8 + S10) with respect to (z, n_z) per cell, PSD-clipped.

    Shapes: r, n (N, 3); l (N,) (μm); params: `Params`.  Returns (h_zz, h_zn, h_nn), each (N,), in
    pN/μm, pN, pN·μm.
    """
    zn = jnp.stack([r[:, 2], n[:, 2]], -1)
    H = jax.vmap(jax.hessian(_surface_zn_energy(params)))(zn, r, n, l)
    return psd_2x2(H[:, 0, 0], H[:, 0, 1], H[:, 1, 1])


def surface_forces_and_hessian(r, n, l, params):
    """−∂E_s/∂z, −∂E_s/∂n_z and the PSD-clipped (z, n_z) Hessian of E_s (S8–S11), per cell.

    E_s,i depends on r_i only through z_i and on n_i only through n_z,i, so its forces
    are (0, 0, F_z) and (0, 0, G_z), and the Hessian of the colony's total E_s with
    respect to all (z, n_z) is block-diagonal: one linearization of its gradient
    (forward over reverse, batched over the cells) evaluated along the two tangents
    "every z up by one" and "every n_z up by one" gives every cell's 2×2 block.  (The
    per-cell ``jax.hessian`` of `surface_hessian_zn`, the test's reference, costs ~5×
    more: it vmaps a scalar program over the cells.)

    Shapes: r, n (N, 3); l (N,).  Returns (F_z, G_z, h_zz, h_zn, h_nn), each
    (N,): pN, pN·μm, pN/μm, pN, pN·μm.
    """
    Fz, Gz, hzz, hzn, hnn = surface_forces_and_raw_hessian(r, n, l, params)
    # each of psd_2x2's outputs reads all three entries: without the boundary XLA:CPU
    # computed the Hessian once per output fusion (`fusion`: 2× the time and the compile)
    hzz, hzn, hnn = psd_2x2(*boundary(hzz, hzn, hnn))
    return Fz, Gz, hzz, hzn, hnn


def surface_forces_and_raw_hessian(r, n, l, params):
    """`surface_forces_and_hessian` without the PSD clipping: (F_z, G_z, h_zz, h_zn, h_nn),
    each (N,), the (z, n_z) Hessian as it is (indefinite where a cell's end is lifted)."""
    def grad_zn(z, nz):
        return jax.grad(lambda z, nz: jnp.sum(surface_energy(r.at[:, 2].set(z), n.at[:, 2].set(nz), l, params)),
                        argnums=(0, 1))(z, nz)

    (gz, gn), lin = jax.linearize(grad_zn, r[:, 2], n[:, 2])
    one, zero = jnp.ones_like(l), jnp.zeros_like(l)
    hzz, _ = lin(one, zero)   # ∂(g_z, g_n)/∂z
    hzn, hnn = lin(zero, one)  # ∂(g_z, g_n)/∂n_z; h_nz = h_zn up to round-off (not used)
    return -gz, -gn, hzz, hzn, hnn


def contact_gn_weights(r, n, l, alive, params, pairs, closest):
    """Per pair: ends (i, j) (M,), φ''(δ) of S6 (M,) pN/μm (0 if masked or apart),
    unit separation ê (a triple of (M,) columns, `vec`), arc positions s_i, s_j (M,) μm."""
    valid, (ic, jc), args = gather_pair_cols(r, n, l, alive, pairs)
    return (ic, jc) + gn_entry_weights(valid, args, params, closest)


def gn_entry_weights(valid, args, params, closest):
    """The per-pair part of `contact_gn_weights`, on gathered pairs (`energy.gather_pair_cols`):
    (w, ê, s_i, s_j)."""
    d, si, sj = closest_separation_cols(*args, closest)
    # floored, not masked: D only sets the step's stability, and ê of a d = 0 pair is moot
    dist = jnp.sqrt(jnp.maximum(dot(d, d), 1e-30))
    e = tuple(dc / dist for dc in d)
    delta = 2.0 * params.R - dist
    w = 3.75 * params.E0 * jnp.sqrt(params.R) * safe_sqrt(delta)  # φ''(δ), 0 if apart
    w = jnp.where(valid, w, 0.0)
    return w, e, si, sj


def gn_moments(w, e, si, sj):
    """Each pair's terms of `contact_gn_sums` at its two ends: (M, 3, 6) for i and for j,
    φ''(δ) s^k êêᵀ (k = 0, 1, 2; packed symmetric entries)."""
    ee = jnp.stack([e[a] * e[b] for a, b in _SYM], -1)  # (M, 6)
    wee = w[:, None] * ee

    def moments(s):
        # (1, s, s²) ⊗ wee as a broadcast product (M, 3, 6): the same products as a stack of
        # wee, s·wee and s²·wee (1·x = x); measured alone on 5,120 entries no faster than the
        # stack (0.273 against 0.275 ms median, docs/performance.md)
        return jnp.stack([jnp.ones_like(s), s, s * s], 1)[:, :, None] * wee[:, None, :]

    return moments(si), moments(sj)


def contact_gn_blocks(r, n, l, alive, params, pairs, closest=None, kink=False):
    """Σ_j φ''(δ_ij) u_i u_iᵀ per cell, u_i = (ê, s_i ê) (Gauss–Newton of S6), plus
    (``kink``) the near-parallel kink term of `contact_kink_sums` on the n–n block.

    Args:
      r, n: (N, 3); l: (N,); alive: (N,); pairs: (2, M) as in `energy`;
      closest: optional (σ*, τ*) from `energy.pair_closest`.

    Returns:
      (N, 6, 6) PSD blocks in the coordinates (r, n), pN/μm etc.
    """
    S = contact_gn_sums(r, n, l, alive, params, pairs, closest, kink)
    blocks = [[_sym3(S[:, a]) for a in (0, 1)], [_sym3(S[:, 1]), _sym3(S[:, 2])]]
    return jnp.concatenate([jnp.concatenate(row, -1) for row in blocks], -2)


_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # packed order of a symmetric 3×3
_SYM_INDEX = {**{ab: m for m, ab in enumerate(_SYM)}, **{ab[::-1]: m for m, ab in enumerate(_SYM)}}


def _sym3(v):
    """(N, 6) packed symmetric (xx, xy, xz, yy, yz, zz) → (N, 3, 3)."""
    return jnp.stack([jnp.stack([v[:, _SYM_INDEX[a, b]] for b in range(3)], -1) for a in range(3)], -2)


def packed_stiffness(S, surface, kappa):
    """The stepper's 6×6 stiffness D per cell, as an entry accessor D(a, b) → (N,).

    D = contacts + surface + constraint curvature, from S (N, 3, 6) of
    `contact_gn_sums`, surface = (h_zz, h_zn, h_nn) of `surface_forces_and_hessian`
    (on the (z, n_z) entries) and kappa (N,) added on the n–n diagonal.  For
    `mobility.implicit_solve`, which needs entries only (no 6×6 array is built).
    """
    hzz, hzn, hnn = surface

    def D(a, b):
        v = S[:, (a >= 3) + (b >= 3), _SYM_INDEX[a % 3, b % 3]]
        if (a, b) == (2, 2):
            v = v + hzz
        elif (a, b) in ((2, 5), (5, 2)):
            v = v + hzn
        elif (a, b) == (5, 5):
            v = v + hnn
        if a >= 3 and a == b:
            v = v + kappa
        return v

    return D


def contact_gn_sums(r, n, l, alive, params, pairs, closest=None, kink=False):
    """The contact blocks of `contact_gn_blocks` (S6) in packed form, (N, 3, 6).

    Args as in `contact_gn_blocks`; S_k in pN/μm · μm^k.  With ``kink`` (the
    stepper's default) the near-parallel kink term of `contact_kink_sums` is added
    to S_2 (the n–n block).

    Since u_i u_iᵀ = [[êêᵀ, s_i êêᵀ], [s_i êêᵀ, s_i² êêᵀ]], the 6×6 block of
    cell i is fixed by S_k = Σ_j φ''(δ_ij) s_i^k êêᵀ, k = 0, 1, 2 (the rr, rn
    and nn blocks); ``out[:, k]`` holds S_k's six entries (xx, xy, xz, yy, yz,
    zz).  18 numbers per cell and pair end instead of 36.
    """
    N = r.shape[0]
    ic, jc, w, e, si, sj = contact_gn_weights(r, n, l, alive, params, pairs, closest)
    gn_ends = (ic, jc) + gn_moments(w, e, si, sj)
    kink_ends = None
    if kink:
        kic, kjc, kw, g_i, g_j = kink_weights(r, n, l, alive, params, pairs)
        kink_ends = (kic, kjc) + kink_outer_products(kw, g_i, g_j)
    return summed_blocks(N, r.dtype, gn_ends, kink_ends)


def summed_blocks(N: int, dtype, gn_ends, kink_ends=None):
    """The per-cell sums of the contact stiffness terms, (N, 3, 6), in the one order they are summed.

    gn_ends = (i, j, m_i, m_j): each pair's ends (M,) and Gauss–Newton moments (M, 3, 6)
    (`gn_moments`), summed at i, then at j; kink_ends = (i, j, k_i, k_j) with the kink
    terms (M, 6) (`kink_outer_products`, ends in `kink_order`), summed apart in the same way
    and then added to the n–n block (S_2).  Used by `contact_gn_sums` and
    `pair_sums.contact_terms`."""
    ic, jc, mi, mj = gn_ends
    out = jnp.zeros((N, 3, 6), dtype).at[ic].add(mi).at[jc].add(mj)
    if kink_ends is None:
        return out
    kic, kjc, ki, kj = kink_ends
    return with_kink(out, jnp.zeros((N, 6), dtype).at[kic].add(ki).at[kjc].add(kj))


def with_kink(S, K):
    """The contact blocks S (N, 3, 6) with the kink sums K (N, 6, packed) added to their
    n–n block (S_2): the last step of `summed_blocks`."""
    return S.at[:, 2].add(K)


def kink_weights(r, n, l, alive, params, pairs):
    """Per pair: ends (i, j) (M,), weight w (M,) pN/μm, and g_i, g_j (triples of (M,) columns, μm) of the kink term.

    The two ends of the overlapping stretch (`geometry.overlap_end_parameters`,
    "lo" and "hi") give the overlaps δ_lo, δ_hi and h = δ_lo − δ_hi = d_hi − d_lo;
    g_i = ∂h/∂n_i = s_hi ê_hi − s_lo ê_lo and g_j = ∂h/∂n_j = −(t_hi ê_hi − t_lo ê_lo)
    at fixed end parameters (ê the unit separation, s, t the arc positions, as in
    `contact_gn_weights`); w = φ'(δ) τ(θ)/max(|h|, `KINK_FLOOR_R`·R) with φ'(δ) =
    (5/2) E0 R^{1/2} δ^{3/2} (minus the adhesion Σ_cc πR, clipped at 0) at
    δ = 2R − min(d_lo, d_hi), and τ(θ) = (1 − sin²θ/`KINK_WINDOW_SIN2`)₊² a taper
    in the angle θ between the cells (crossing cells have no such kink).
    """
    pairs = kink_order(pairs)
    valid, (ic, jc), args = gather_pair_cols(r, n, l, alive, pairs)
    return (ic, jc) + kink_entry_weights(valid, args, params)


def kink_order(pairs):
    """The pairs (2, M) as (lower slot, higher slot), the order `kink_weights` takes them in."""
    # the stretch is found on cell i's axis, which makes the weights depend (slightly) on
    # the order of the pair: take every pair as (lower slot, higher slot), so that a
    # contact list (division pairs come as (new slot, old slot)) gives the blocks of
    # all pairs exactly
    return jnp.stack([jnp.minimum(pairs[0], pairs[1]), jnp.maximum(pairs[0], pairs[1])])


def kink_entry_weights(valid, args, params):
    """The per-pair part of `kink_weights`, on pairs gathered in `kink_order`: (w, g_i, g_j)."""
    ri, ni, li, rj, nj, lj = args
    lo_s, lo_t, hi_s, hi_t = overlap_end_parameters_cols(ri, ni, li, rj, nj, lj)

    def end(sig, tau):
        dv, si, sj = closest_separation_cols(ri, ni, li, rj, nj, lj, (sig, tau))
        dist = jnp.sqrt(jnp.maximum(dot(dv, dv), 1e-30))
        return dist, tuple(dc / dist for dc in dv), si, sj

    d_lo, e_lo, si_lo, sj_lo = end(lo_s, lo_t)
    d_hi, e_hi, si_hi, sj_hi = end(hi_s, hi_t)
    h = d_hi - d_lo
    g_i = tuple(si_hi * a - si_lo * b for a, b in zip(e_hi, e_lo))
    g_j = tuple(-(sj_hi * a - sj_lo * b) for a, b in zip(e_hi, e_lo))
    delta = jnp.maximum(2.0 * params.R - jnp.minimum(d_lo, d_hi), 0.0)
    slope = 2.5 * params.E0 * jnp.sqrt(params.R) * delta * safe_sqrt(delta)  # φ'(δ)
    if params.Sigma0_cc is not None:
        slope = jnp.where(delta > 0, jnp.maximum(slope - params.Sigma0_cc * jnp.pi * params.R, 0.0), 0.0)
    sin2 = 1.0 - dot(ni, nj) ** 2
    taper = jnp.square(jnp.clip(1.0 - sin2 / KINK_WINDOW_SIN2, 0.0, 1.0))
    w = slope * taper / jnp.maximum(jnp.abs(h), KINK_FLOOR_R * params.R)
    return jnp.where(valid, w, 0.0), g_i, g_j


def kink_outer_products(w, g_i, g_j):
    """Each pair's terms of `contact_kink_sums` at its two ends: (M, 6) w g gᵀ (packed) for i and j."""
    def outer(g):
        return w[:, None] * jnp.stack([g[a] * g[b] for a, b in _SYM], -1)

    return outer(g_i), outer(g_j)


def contact_kink_sums(r, n, l, alive, params, pairs):
    """Secant stiffness of the near-parallel kink of S6 on the n–n block, packed (N, 6).

    Why.  For two nearly parallel overlapping cells the closest point of S6 is
    one end of their overlapping stretch, and it jumps to the other end as the
    pair passes through parallel.  Near there d = min(d_lo, d_hi), so
    E = φ(max(δ_lo, δ_hi)) = φ(δ̄) + (φ'/2)|h| + O(h²) with h = δ_lo − δ_hi
    smooth: a V in h, continuous but with a gradient that jumps by φ'(δ) ∇h
    (Danskin), e.g. for a scissor tilt x of cell i in the plane of the pair
    h ≈ ℓ x and the torque jumps by φ'ℓ: constant, whatever the step.  The
    Gauss–Newton term φ''∇δ∇δᵀ sees none of this; a step of dt = 2 s overshoots
    the kink and the pair flips its tilt every step (period-2 chatter).

    The term.  The quadratic q(h) = (φ'/2)(h² + h0²)/(2|h0|) touches (φ'/2)|h| at
    h = ±h0 and lies above it (majorant of the V, as in iteratively reweighted
    least squares): its curvature in q_i is (φ'/2) g_i g_iᵀ/|h|.  Block Jacobi
    (one cell's block at a time, its neighbour held) moves both cells of the pair
    toward the kink; twice that curvature, φ' g_i g_iᵀ/|h|, bounds the joint
    curvature (2 diag(g_i g_iᵀ, g_j g_jᵀ) ⪰ (g_i; g_j)(g_i; g_j)ᵀ), so the step is a
    majorize–minimize step: it lands at most on the kink (for the scissor x: each
    cell moves x/2) and never across it; the sliding mode of continuous time
    (the pair held parallel) is what it converges to.  Only D changes: the forces
    stay the exact ``jax.grad`` of S6, so the scheme's consistency is unchanged, and
    with |h| floored (`KINK_FLOOR_R`) D is bounded, so M/dt dominates as dt → 0.
    Weights and g: `kink_weights`.  The r-parts ∂h/∂r = ê_lo − ê_hi (≈ 0 for
    near-parallel cells) are left out (D stays PSD and packed).

    Args as in `contact_gn_sums` (no ``closest``: the ends are found here).
    Returns (N, 6) entries (xx, xy, xz, yy, yz, zz) of Σ w g gᵀ, pN·μm.
    """
    N = r.shape[0]
    ic, jc, w, g_i, g_j = kink_weights(r, n, l, alive, params, pairs)
    ki, kj = kink_outer_products(w, g_i, g_j)
    out = jnp.zeros((N, 6), r.dtype)
    return out.at[ic].add(ki).at[jc].add(kj)
