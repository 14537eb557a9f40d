r"""A line of M cells on the surface under end compression (seed S18–S22, Supp. Fig. 3).

The line.  M cells of cylinder length ℓ (μm) lie end to end along x at rest on the
surface (z = R − δ0, θ = 0), and two frictionless flat pistons ⊥ x̂ push on the two
outer caps with a constant force F (pN).  The pistons' potential is F times the
extent of the line,

    U_p = F [x_M + (ℓ/2) n_x,M + R − (x_1 − (ℓ/2) n_x,1 − R)]        (pN·μm)

(a flat wall touches a spherocylinder at its extreme point, x ± (ℓ/2)|n_x| ± R), so
the total energy is E(q) = E_S16(q) + U_p(q), with E_S16 the simulator's own
`physics.energy.total_energy` (surface S8–S11 and Hertz S6, never re-derived).

Coordinates.  Per cell q = (x, y, z, u_θ, u_φ), all in μm: centre (x, y, z) and
n = (cos θ cos φ, cos θ sin φ, sin θ) with θ = 2u_θ/ℓ, φ = 2u_φ/ℓ (u is the
displacement of the cell's end by the rotation).  Hessians are in pN/μm.  A block
is named by its fields: "zt" (heights and tilts: S22's h and θ), "z" (rotations
forbidden), "t" (translations forbidden), "xzt" (every degree of freedom in the xz
plane), "yp" (in-plane: y and azimuth φ), "xyztp" (all).

Equilibrium.  Under F every contact carries F and overlaps by δ_cc(F) (Hertz S6:
F = (5/2) E0 R^{1/2} δ_cc^{3/2}); the spacing is solved from the simulator's pair
energy (`contact_spacing`), z is the rest height, θ = φ = y = 0 by symmetry
(`line_equilibrium`), and the gradient of the full energy there vanishes (tested).  The Hessian is taken there
(`line_hessian`, ``jax.hessian``), and F_c is where the lowest eigenvalue of a
block crosses zero (`critical_force`, bisection).  Global translations in x and y
are exact zero modes (the pistons push with the same force on both ends); they are
projected out of the blocks that contain them.

What the hinge algebra says (docs/modes.md; tests/models/test_line_modes.py checks
the numerics against it).  To second order, contact i (between cells i and i+1) has
the vertical offset w_i = h_{i+1} − h_i − (ℓ/2)(θ_i + θ_{i+1}) of the two facing
ends, and costs −F[(ℓ/4)(θ_i² + θ_{i+1}²) + w_i²/(2D)], D = 2R − δ_cc; the pistons
add −(ℓ/4)Fθ² to the end cells; the surface gives diag(3Eℓ, b3) per cell (S12–S13,
S40).  Hence (`closed_thresholds`):

    translations forbidden:  F_c = b3 / (ℓ + (ℓ²/D) cos²(π/2M))     (longest tilt mode)
    rotations forbidden:     F_c = 3EℓD / (4 cos²(π/2M))            (highest mode)
    continuum (S20–S22):     c1 = a/D, c2 = (ℓ + ℓ²/D)/a, c3 = 2ℓ/D,
                             λ1 = 3Eℓ/a, λ2 = b3/a (a = ℓ + D), λ2/c2 = b3/(ℓ + ℓ²/D)

Units μm, pN, pN·μm; shapes as stated per function; float64 throughout.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ...physics.energy import pair_energy, total_energy
from .cell import rest_height
from .peeling import b3
from .search import bisect

__all__ = ["LINE_FIELDS", "LINE_BLOCKS", "line_state", "line_pairs", "line_energy",
           "contact_spacing", "line_equilibrium", "line_derivatives", "line_hessian", "block_lowest", "lowest_at",
           "critical_force",
           "participation_ratio", "mode_number", "closed_thresholds", "line_scan",
           "euler_rod_hessian", "euler_critical_force", "euler_closed"]

#: the per-cell fields of the line's coordinates q (M, 5), all μm
LINE_FIELDS = "xyztp"
#: the blocks studied: heights+tilts, rotations forbidden, translations forbidden,
#: the xz plane, in-plane, all
LINE_BLOCKS = ("zt", "z", "t", "xzt", "yp", "xyztp")


def line_state(q, l):
    """Centres r (M, 3) μm and orientations n (M, 3) of the line's coordinates q (M, 5).

    q = (x, y, z, u_θ, u_φ) per cell (μm); θ = 2u_θ/ℓ, φ = 2u_φ/ℓ (rad); ℓ scalar μm.
    """
    th, ph = 2.0 * q[:, 3] / l, 2.0 * q[:, 4] / l
    n = jnp.stack([jnp.cos(th) * jnp.cos(ph), jnp.cos(th) * jnp.sin(ph), jnp.sin(th)], -1)
    return q[:, :3], n


def line_pairs(M: int):
    """Pairs (i, i+1) and (i, i+2) (int (2, P)): every pair that can touch in the line.

    Cells further apart are ≥ ℓ + 2R apart at the ends and never overlap; the
    next-nearest pairs are listed so that a too-short ℓ would still be counted.
    """
    i1 = jnp.arange(M - 1)
    i2 = jnp.arange(max(M - 2, 0))
    return jnp.stack([jnp.concatenate([i1, i2]), jnp.concatenate([i1 + 1, i2 + 2])])


def line_energy(q, l, params, F, m=None):
    """E_S16 + U_p (pN·μm) of the line: simulator's total energy plus the pistons' F·extent.

    q (C, 5) μm (see `line_state`), ℓ scalar μm, F pN (≥ 0 compresses); the first m
    cells (default all C; m may be traced) are the line, the rest dead padding (the
    simulator's alive mask), so one compiled program serves every M ≤ C.
    """
    C = q.shape[0]
    m = C if m is None else m
    r, n = line_state(q, l)
    alive = jnp.arange(C) < m
    e = total_energy(r, n, jnp.full((C,), l), alive, params, line_pairs(C))
    last = jnp.asarray(m) - 1
    extent = q[last, 0] - q[0, 0] + 0.5 * l * (n[last, 0] + n[0, 0]) + 2.0 * params.R
    return e + F * extent


def _hertz_overlap(F, params):
    """δ_cc of one end-to-end contact carrying F (μm): F = (5/2)E0R^{1/2}δ^{3/2} (S6)."""
    return (2.0 * F / (5.0 * params.E0 * jnp.sqrt(params.R))) ** (2.0 / 3.0)


@jax.jit
def contact_spacing(l, params, F):
    """Centre spacing a (μm) at which two end-to-end cells push with force F (pN).

    Bisection (100 halvings of [ℓ + 0.05R, ℓ + 2R]) on −∂E_pair/∂a = F, with E_pair the
    simulator's `physics.energy.pair_energy` (S6) of two collinear cells.
    """
    l = jnp.asarray(l, params.R.dtype)
    ex = jnp.asarray([1.0, 0.0, 0.0], l.dtype)

    def push(a):
        return -jax.grad(lambda a: pair_energy(0.0 * ex, ex, l, a * ex, ex, l, params))(a)

    return bisect(lambda a: push(a) > F, l + 0.05 * params.R, l + 2.0 * params.R, 100)


def line_equilibrium(M: int, l, params, F, capacity: int | None = None):
    """Equilibrium q (C, 5) of M cells under the pistons' force F (pN), padded to
    C ≥ M cells (default the next power of two ≥ 8: one compiled Hessian for all M ≤ C).

    Force balance: every contact carries F (the pistons push each end with F and the
    contacts are horizontal), so the centres are evenly spaced at `contact_spacing`
    and every cell sits at the rest height z0 of S13 (`cell.rest_height`), θ = φ = 0.
    The residual |∇E| of the full energy there is returned by `line_hessian`
    (the tests require it to vanish).  Padding cells sit far away, dead.
    """
    C = int(capacity or _capacity(M))
    l = jnp.asarray(l, params.R.dtype)
    a = contact_spacing(l, params, F)
    i = jnp.arange(C)
    x = jnp.where(i < M, (i - 0.5 * (M - 1)) * a, 1e3 * (i + 1) * (l + 2.0 * params.R))
    q = jnp.zeros((C, 5), l.dtype).at[:, 0].set(x).at[:, 2].set(rest_height(l, params))
    return q


@jax.jit
def _derivatives(q, l, params, F, m):
    g = jax.grad(line_energy)(q, l, params, F, m)
    H = jax.hessian(line_energy)(q, l, params, F, m)
    C = q.shape[0]
    return g, H.reshape(5 * C, 5 * C)


def line_derivatives(q, l, params, F, M: int | None = None):
    """Gradient (M, 5) (pN) and Hessian (5M, 5M) (pN/μm) of `line_energy` at q (C, 5),
    numpy, cell-major (cell 0: x, y, z, u_θ, u_φ; cell 1: ...); M ≤ C live cells."""
    M = q.shape[0] if M is None else int(M)
    l = jnp.asarray(l, params.R.dtype)
    g, H = _derivatives(q, l, params, jnp.asarray(F, l.dtype), M)
    return np.asarray(g)[:M], np.asarray(H)[: 5 * M, : 5 * M]


def line_hessian(q, l, params, F, M: int | None = None):
    """Hessian of `line_energy` at q (pN/μm), numpy (5M, 5M), symmetrised, and the
    residual |∇E| (pN) there (`line_derivatives`)."""
    g, H = line_derivatives(q, l, params, F, M)
    return 0.5 * (H + H.T), float(np.linalg.norm(g))


def _block_index(M, block):
    cols = [LINE_FIELDS.index(c) for c in block]
    return np.asarray([5 * i + c for i in range(M) for c in cols])


def _zero_modes(M, block):
    """Orthonormal basis (k, M·len(block)) of the block's exact zero modes: x, y translations."""
    vs = []
    for f in "xy":
        if f in block:
            v = np.zeros((M, len(block)))
            v[:, block.index(f)] = 1.0 / math.sqrt(M)
            vs.append(v.reshape(-1))
    return np.stack(vs) if vs else np.zeros((0, M * len(block)))


def block_lowest(H, M, block):
    """Lowest eigenvalue (pN/μm) and its eigenvector (M, len(block)) of a block of H.

    H (5M, 5M) from `line_hessian`; block a string of `LINE_FIELDS` (e.g. "zt").  The
    translation zero modes of the block (x, y) are projected out first (numpy eigh).
    """
    idx = _block_index(M, block)
    Hb = np.asarray(H)[np.ix_(idx, idx)]
    Z = _zero_modes(M, block)
    n = Hb.shape[0]
    if Z.shape[0]:
        # orthonormal complement of the zero modes: QR of [Zᵀ | I]
        Qf, _ = np.linalg.qr(np.concatenate([Z.T, np.eye(n)], 1))
        Q = Qf[:, Z.shape[0]:n]
        w, V = np.linalg.eigh(Q.T @ Hb @ Q)
        vec = Q @ V[:, 0]
    else:
        w, V = np.linalg.eigh(Hb)
        vec = V[:, 0]
    return float(w[0]), vec.reshape(M, len(block))


def _capacity(M):
    return max(8, 1 << (int(M) - 1).bit_length())


def lowest_at(M: int, block: str, l, params, F) -> dict:
    """The line's equilibrium under F (pN) and the lowest eigenpair of a block there:
    dict ``lam`` (pN/μm), ``mode`` (M, len(block)), ``q`` (M, 5) μm, ``residual`` (pN)."""
    q = line_equilibrium(M, l, params, F)
    H, res = line_hessian(q, l, params, F, M)
    lam, vec = block_lowest(H, M, block)
    return dict(lam=lam, mode=vec, q=np.asarray(q)[:M], residual=res)


def critical_force(M: int, l, params, block: str = "zt", F_lo=1e-6, F_hi=None,
                   xtol: float = 1e-10, max_expand: int = 12) -> dict:
    """F_c (pN): the smallest load at which the lowest eigenvalue of a block turns < 0.

    λ_min(F) of `block_lowest` at the equilibrium of each F, bracketed from F_hi
    (default b3/ℓ, the single cell's threshold, `peeling.b3`; doubled until the block
    is unstable) and solved by Brent's method (relative xtol).  Returns a dict:
    ``F_c`` (pN; 0.0 when already unstable at F_lo, None when stable up to
    2^max_expand F_hi), ``mode`` (M, len(block)) the critical eigenvector (taken at
    F_c(1 + 1e-8), where it is the null vector: independent of the coordinates'
    units), ``overlap`` δ_cc (μm) and ``residual`` |∇E| (pN) of the equilibrium.
    """
    from scipy.optimize import brentq

    l = jnp.asarray(l, params.R.dtype)
    lam = lambda F: lowest_at(M, block, l, params, F)["lam"]  # noqa: E731
    F_c = None
    if lam(F_lo) < 0:
        F_c = 0.0
    else:
        hi = float(b3(l, params) / l) if F_hi is None else float(F_hi)
        lo = F_lo
        for _ in range(max_expand):
            if lam(hi) < 0:
                F_c = brentq(lam, lo, hi, xtol=1e-300, rtol=xtol)
                break
            lo, hi = hi, 2.0 * hi
    if F_c is None:
        return dict(F_c=None, mode=None, overlap=None, residual=None)
    at = lowest_at(M, block, l, params, max(F_c * (1 + 1e-8), F_lo))
    q = at["q"]
    overlap = float(l + 2.0 * params.R - np.mean(np.diff(q[:, 0]))) if M > 1 else 0.0
    return dict(F_c=F_c, mode=at["mode"], overlap=overlap, residual=at["residual"])


def participation_ratio(mode):
    """Participation ratio (Σ_i w_i)² / (M Σ_i w_i²), w_i = Σ_d v_{i,d}² of mode (M, d).

    1 for a mode spread evenly over all M cells, 1/M for one cell; a half sine
    envelope gives 2/3 (large M).  Dimensionless.
    """
    w = np.sum(np.asarray(mode, float) ** 2, -1)
    return float(np.sum(w) ** 2 / (w.shape[0] * np.sum(w * w)))


def mode_number(mode, block: str, tol: float = 1e-3):
    """Mode number 1 + (sign changes along the line) of the mode's dominant field.

    mode (M, len(block)); the dominant field is the column of largest norm;
    components below tol × max are skipped.  1 = the longest standing wave
    (Euler's first mode), M = the shortest (alternating).  Returns (number, field).
    """
    v = np.asarray(mode, float)
    c = int(np.argmax(np.sum(v * v, 0)))
    f = v[:, c]
    f = f[np.abs(f) > tol * np.max(np.abs(f))]
    return 1 + int(np.sum(np.sign(f[1:]) != np.sign(f[:-1]))), block[c]


def closed_thresholds(M: int, l, params) -> dict:
    """The hinge model's thresholds (module docstring), pN, for M cells of length ℓ.

    ``t``: translations forbidden, b3/(ℓ + (ℓ²/D)cos²(π/2M)); ``z``: rotations
    forbidden, 3EℓD/(4cos²(π/2M)) (None for M = 1: no contact); ``continuum``:
    λ2/c2 = b3/(ℓ + ℓ²/D) (S22's "F > λ2/c2", M → ∞).  D = 2R − δ_cc(F) depends on F
    (Hertz S6), so each is the root of F = f(D(F)) (Brent).  b3 from the energy
    (`peeling.b3`), E = E_surface.
    """
    from scipy.optimize import brentq

    l = float(l)
    B, R, E = float(b3(jnp.asarray(l, params.R.dtype), params)), float(params.R), float(params.E_surface)
    E0 = float(params.E0)
    c2 = math.cos(math.pi / (2 * M)) ** 2
    F_top = 2.5 * E0 * math.sqrt(R) * (1.999 * R) ** 1.5  # δ_cc → 2R: the centre lines touch

    def root(f):
        g = lambda F: F - f(2.0 * R - (2.0 * F / (5.0 * E0 * math.sqrt(R))) ** (2.0 / 3.0))  # noqa: E731
        return brentq(g, 0.0, F_top, xtol=1e-300, rtol=1e-14) if g(F_top) > 0 else None

    return dict(t=root(lambda D: B / (l + l * l * c2 / D)),
                z=root(lambda D: 3.0 * E * l * D / (4.0 * c2)) if M > 1 else None,
                continuum=root(lambda D: B / (l + l * l / D)))


def line_scan(Ms, l, params, blocks=("zt", "z", "t", "xzt", "yp", "xyztp")) -> list[dict]:
    """Rows {M, block, F_c, mode_number, field, pr, pr_cells} for each M and block."""
    rows = []
    for M in Ms:
        for block in blocks:
            out = critical_force(int(M), l, params, block)
            row = dict(M=int(M), block=block, F_c=out["F_c"], mode_number=None, field=None,
                       pr=None, pr_cells=None)
            if out["mode"] is not None:
                k, f = mode_number(out["mode"], block)
                pr = participation_ratio(out["mode"])
                row.update(mode_number=k, field=f, pr=pr, pr_cells=pr * int(M))
            rows.append(row)
    return rows


# --- Euler buckling (S18), for contrast -------------------------------------------------

def _rod_energy(h, kappa, a, F):
    """S18 on a lattice: ½Σ κ(Δ²h)²/a³ − ½F Σ(Δh)²/a, h (M,) μm, pinned ends h_0 = h_{M+1} = 0."""
    hp = jnp.concatenate([jnp.zeros(1), h, jnp.zeros(1)])
    d1 = jnp.diff(hp)
    d2 = hp[2:] - 2.0 * hp[1:-1] + hp[:-2]
    return 0.5 * kappa * jnp.sum(d2 * d2) / a**3 - 0.5 * F * jnp.sum(d1 * d1) / a


_rod_hessian = jax.jit(jax.hessian(_rod_energy))


def euler_rod_hessian(M: int, kappa, a, F):
    """Hessian (M, M) pN/μm of the discrete S18 rod (M interior nodes of spacing a μm,
    bending rigidity κ pN·μm², load F pN), by ``jax.hessian``."""
    return _rod_hessian(jnp.zeros(M), kappa, a, F)


def euler_critical_force(M: int, kappa, a, rtol: float = 1e-12) -> dict:
    """F_c (pN), mode number and participation ratio of the S18 rod, by bisection on the
    lowest eigenvalue of `euler_rod_hessian` (as `critical_force` does for the line)."""
    lo, hi = 0.0, 4.0 * kappa / a**2 * 4.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if np.linalg.eigvalsh(np.asarray(euler_rod_hessian(M, kappa, a, mid)))[0] < 0:
            hi = mid
        else:
            lo = mid
    w, V = np.linalg.eigh(np.asarray(euler_rod_hessian(M, kappa, a, hi)))
    mode = V[:, :1]
    return dict(F_c=0.5 * (lo + hi), mode_number=mode_number(mode, "z")[0],
                pr=participation_ratio(mode))


def euler_closed(M: int, kappa, a):
    """Closed form of the lattice S18 rod: F_c = (4κ/a²) sin²(π/(2(M+1))) → κπ²/L², pN."""
    return 4.0 * kappa / a**2 * math.sin(math.pi / (2 * (M + 1))) ** 2
