r"""Softest modes of a colony frame, and whether reorientations happen where they are.

The Hessian.  The energy is the simulator's `physics.energy.total_energy` (S16: the
surface terms S8–S11 of every cell and the Hertz contacts S6 of every pair of the
frame's KD-tree candidate list, `forces.contact_pairs`).  Each cell i moves by
u_i = (Δx, Δy, Δz, a_i, b_i) (all μm): its centre by (Δx, Δy, Δz) and its
orientation by

    n_i(a, b) = (n_i + (a e_up,i + b e_side,i)/(ℓ_i/2)) / |…|            (a retraction)

with e_up = (ẑ − n_z n)/|…| (the tilt that raises n_z: S22's θ for a flat cell) and
e_side = n × e_up (in the surface, for a flat cell); a and b are the displacements of
the cell's end (as in `models.stability.line`).  H = ∂²E/∂u² at u = 0 (pN/μm) is
never formed: Hessian–vector products feed a Lanczos iteration with full reorthogonalisation
(`lanczos_lowest`), whose lowest Ritz pairs are the softest modes.  Two sets of
degrees of freedom, as for the line: ``"all"`` (5 per cell; the global x and y
translations, exact zero modes, are projected out) and ``"out"`` (Δz and a only: the
out-of-plane modes of verticalization, S22's h and θ).

The products.  ``method="fd"`` (default): H v = (∇E(hv) − ∇E(−hv))/2h, central
differences of the exact gradient ``jax.grad`` (h·max|v| = `FD_STEP` = 1e-6 μm;
error O(h²)).  ``method="ad"``: ``jax.jvp`` of ``jax.grad``, the autodiff Hessian of
the simulator's energy, which is *not* the Hessian where a contact's closest points
are interior to a segment: `physics.geometry.closest_parameters` returns σ*, τ* under
``stop_gradient`` (exact gradients by the envelope theorem, but the second derivative
then lacks −f_qs f_ss⁻¹ f_sq, the closest points' own motion).  Between two crossing
cells, sliding one along the other changes nothing (H = 0), while "ad" gives
V'(d)/d (tested; docs/modes.md).  End-to-end contacts (the line) are unaffected.

A frame is not an equilibrium (the colony grows), so H is the Hessian at a
non-stationary point of this parametrisation (the retraction is of second order,
so H is the Riemannian Hessian of E on (R³ × S²)^N).

Events.  For each reorientation event of `events.reorientation_events` (t_r: the
peak in-plane force before |n_z| > 0.25), `event_mode_ranks` takes the last frame at
least ``lag_s`` before t_r, the softest modes there, each candidate cell's weight
w_i = Σ_modes Σ_dof v_i² and the rank of the event's cell among the candidates (the
surface cells with |n_z| ≤ 0.25: the ones that could reorient), against a random
cell (percentile uniform on (0, 1)) and against the rank by surface pressure
(`forces.cell_contact_forces`).

Units μm, pN, pN/μm; numpy on the host, JAX for the Hessian products and Lanczos.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .events import REORIENT_NZ
from .forces import cell_contact_forces, contact_pairs, pair_contact_forces
from .frame import frame_arrays, surface_cells

__all__ = ["FD_STEP", "MODE_DOFS", "RANKINGS", "tangent_basis", "touching_pairs", "frame_problem", "hessian_vector_product",
           "dense_hessian", "lanczos_lowest", "softest_modes", "mode_weights",
           "event_mode_ranks", "rank_summary"]

#: the rankings of `event_mode_ranks`: softest mode, the n_modes softest, surface
#: pressure, tilt |n_z| (the last two are the baselines beside a random cell)
RANKINGS = ("mode1", "modes", "pressure", "tilt")
#: the degrees of freedom of the frame Hessian: all 5 per cell, or out-of-plane (Δz, a)
MODE_DOFS = {"all": (0, 1, 2, 3, 4), "out": (2, 3)}


def tangent_basis(n):
    """e_up (N, 3), e_side (N, 3): orthonormal tangents at n (N, 3) (module docstring).

    e_up = (ẑ − n_z n)/|…| raises n_z; for |n_z| → 1 (a vertical cell) it falls back to
    (x̂ − n_x n)/|…|.  e_side = n × e_up.
    """
    n = np.asarray(n, float)
    z = np.array([0.0, 0.0, 1.0])
    up = z[None] - n[:, 2:3] * n
    norm = np.linalg.norm(up, axis=1)
    bad = norm < 1e-6
    alt = np.array([1.0, 0.0, 0.0])[None] - n[:, 0:1] * n
    up = np.where(bad[:, None], alt, up)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    return up, np.cross(n, up)


def touching_pairs(r, n, l, params):
    """The pairs i < j (2, K) that overlap (δ_ij > 0, S6) in a frame: the only pairs
    whose Hertz energy (∝ δ^{5/2}, zero with its first two derivatives at δ = 0) enters
    the Hessian at the frame.  Candidates from `forces.contact_pairs` (KD-tree)."""
    cand = contact_pairs(r, l, float(params.R))
    if not cand.shape[1]:
        return cand
    e = pair_contact_forces(r, n, l, params, cand)["energy"]
    return cand[:, e > 0]


def _capacity(N, floor=32):
    return max(floor, 1 << (int(N) - 1).bit_length())


def frame_problem(frame, params, dofs: str = "all", cells=None) -> dict:
    """The padded arrays of one frame's Hessian problem (numpy, float64).

    Args:
      frame: dict with r (N, 3), n (N, 3), l (N,) (μm); params: `Params`;
      dofs: a key of `MODE_DOFS`; cells: optional bool (N,) mask of the cells kept.
    Returns:
      dict: r, n, l, alive, e_up, e_side (capacity C, a power of two, padded with dead
      cells far away), pairs (2, P) padded with out-of-range indices, mask (C, d) of the
      live degrees of freedom, zero (k, C, d) orthonormal zero modes (x, y
      translations for "all"), N, index (N,) of the kept cells in the frame, dofs.
    """
    r, n, l = frame_arrays(frame)
    index = np.nonzero(np.ones(len(l), bool) if cells is None else np.asarray(cells))[0]
    r, n, l = r[index], n[index], l[index]
    N = len(l)
    C = _capacity(N)
    c = r.mean(axis=0) if N else np.zeros(3)
    c[2] = 0.0
    pad = lambda a, fill: np.concatenate([a, np.broadcast_to(fill, (C - N,) + a.shape[1:])])  # noqa: E731
    far = np.stack([1e4 * (np.arange(C - N) + 1), np.zeros(C - N), np.full(C - N, 1e3)], -1)
    rp = np.concatenate([r - c, far])
    npd = pad(n, np.array([1.0, 0.0, 0.0]))
    pairs = touching_pairs(r, n, l, params)
    P = max(_capacity(max(pairs.shape[1], 1), 64), 4 * C)  # few shapes: few compilations
    pairs = np.concatenate([pairs, np.full((2, P - pairs.shape[1]), C)], 1)
    up, side = tangent_basis(npd)
    d = len(MODE_DOFS[dofs])
    mask = np.zeros((C, d))
    mask[:N] = 1.0
    zero = []
    for f in (0, 1):
        if f in MODE_DOFS[dofs]:
            z = np.zeros((C, d))
            z[:N, MODE_DOFS[dofs].index(f)] = 1.0 / math.sqrt(max(N, 1))
            zero.append(z)
    zero = np.stack(zero) if zero else np.zeros((0, C, d))
    return dict(r=rp, n=npd, l=pad(l, 1.0), alive=np.arange(C) < N, e_up=up, e_side=side,
                pairs=pairs, mask=mask, zero=zero, N=N, index=index, dofs=dofs)


def _energy_of(u_full, r, n, l, alive, e_up, e_side, params, pairs):
    import jax.numpy as jnp

    from ..physics.energy import total_energy

    s = 0.5 * l[:, None]
    n2 = n + (u_full[:, 3:4] * e_up + u_full[:, 4:5] * e_side) / s
    n2 = n2 / jnp.linalg.norm(n2, axis=1, keepdims=True)
    return total_energy(r + u_full[:, :3], n2, l, alive, params, pairs)


#: step (μm) of the central differences of the exact gradient in the "fd" products
FD_STEP = 1e-6


@lru_cache(maxsize=None)
def _hvp_fn(dofs: str, method: str = "fd"):
    import jax
    import jax.numpy as jnp

    cols = jnp.asarray(MODE_DOFS[dofs])

    def hvp(v, prob, params):
        """P H P v for v (C, d): projected (live dofs, no zero modes) Hessian product."""
        def proj(x):
            x = x * prob["mask"]
            return x - jnp.einsum("k,kcd->cd", jnp.einsum("kcd,cd->k", prob["zero"], x), prob["zero"])

        C = v.shape[0]

        def grad_u(w):
            full = jnp.zeros((C, 5), w.dtype).at[:, cols].set(w)
            g = jax.grad(_energy_of)(full, prob["r"], prob["n"], prob["l"], prob["alive"],
                                     prob["e_up"], prob["e_side"], params, prob["pairs"])
            return g[:, cols]

        pv = proj(v)
        if method == "ad":
            return proj(jax.jvp(grad_u, (jnp.zeros_like(v),), (pv,))[1])
        h = FD_STEP / jnp.maximum(jnp.max(jnp.abs(pv)), 1e-300)
        return proj((grad_u(h * pv) - grad_u(-h * pv)) / (2.0 * h))

    return hvp


def _device_problem(prob, params):
    import jax.numpy as jnp

    keys = ("r", "n", "l", "alive", "e_up", "e_side", "pairs", "mask", "zero")
    return {k: jnp.asarray(prob[k]) for k in keys}, params.astype(jnp.float64)


def hessian_vector_product(prob, params, v, method: str = "fd"):
    """H v (pN/μm), v (C, d) μm, for a `frame_problem` (projected on its live dofs);
    method "fd" (central differences of the exact gradient, default) or "ad"."""
    import jax

    dev, p = _device_problem(prob, params)
    return np.asarray(jax.jit(_hvp_fn(prob["dofs"], method))(np.asarray(v, float), dev, p))


def dense_hessian(prob, params, method: str = "fd"):
    """The projected Hessian (N d, N d) (pN/μm) of a small frame, column by column from
    `hessian_vector_product` (for tests and small frames; never at 1,000 cells)."""
    import jax

    dev, p = _device_problem(prob, params)
    C, d = prob["mask"].shape
    N = prob["N"]
    eye = np.eye(C * d).reshape(C * d, C, d)
    f = jax.jit(jax.vmap(_hvp_fn(prob["dofs"], method), in_axes=(0, None, None)))
    cols = np.asarray(f(eye, dev, p)).reshape(C * d, C * d)
    keep = prob["mask"].reshape(-1) > 0
    H = cols[np.ix_(keep, keep)]
    return 0.5 * (H + H.T)


@lru_cache(maxsize=None)
def _lanczos_fn(dofs: str, n_iter: int, method: str = "fd"):
    import jax
    import jax.numpy as jnp

    hvp = _hvp_fn(dofs, method)

    def run(v0, prob, params):
        D = v0.size
        shape = v0.shape
        V = jnp.zeros((n_iter + 1, D), v0.dtype).at[0].set(v0.reshape(-1) / jnp.linalg.norm(v0))

        def body(j, st):
            V, a, b = st
            w = hvp(V[j].reshape(shape), prob, params).reshape(-1)
            scale = jnp.linalg.norm(w)
            a = a.at[j].set(V[j] @ w)
            for _ in range(2):  # full reorthogonalisation, twice (classical Gram–Schmidt)
                w = w - V.T @ (V @ w)
            beta = jnp.linalg.norm(w)
            # breakdown (the Krylov space is invariant: all live dofs spanned): stop with zeros
            done = beta <= 1e-10 * scale
            beta = jnp.where(done, 0.0, beta)
            b = b.at[j].set(beta)
            V = V.at[j + 1].set(jnp.where(done, 0.0, w / jnp.where(done, 1.0, beta)))
            return V, a, b

        a0 = jnp.zeros(n_iter, v0.dtype)
        return jax.lax.fori_loop(0, n_iter, body, (V, a0, a0))

    return jax.jit(run)


def lanczos_lowest(prob, params, n_modes: int = 4, n_iter: int = 200, seed: int = 0,
                   method: str = "fd") -> dict:
    """Lowest eigenpairs of the projected Hessian of a `frame_problem` by Lanczos on HVPs.

    n_iter Lanczos steps with full reorthogonalisation from a random live start vector
    (stopping with zeros at a breakdown, when the live dofs are all spanned); the Ritz
    pairs of the tridiagonal matrix T (numpy eigh), without the spurious zero block.  Returns dict ``eigenvalues`` (n_modes,) pN/μm
    ascending, ``modes`` (n_modes, N, d) unit vectors (μm/μm), ``residuals`` (n_modes,)
    |H v − λ v| = β_m |s_m| (pN/μm), ``n_iter`` the steps used.
    """
    dev, p = _device_problem(prob, params)
    C, d = prob["mask"].shape
    N = prob["N"]
    m = int(n_iter)  # fixed (one compiled program per size); past breakdown T is zero
    rng = np.random.default_rng(seed)
    v0 = rng.standard_normal((C, d)) * prob["mask"]
    v0 -= np.einsum("k,kcd->cd", np.einsum("kcd,cd->k", prob["zero"], v0), prob["zero"])
    V, a, b = (np.asarray(x) for x in _lanczos_fn(prob["dofs"], m, method)(v0, dev, p))
    T = np.diag(a) + np.diag(b[:-1], 1) + np.diag(b[:-1], -1)
    w, S = np.linalg.eigh(T)
    Y = S.T @ V[:m]  # Ritz vectors; those of the zero block past a breakdown vanish
    real = np.nonzero(np.linalg.norm(Y, axis=1) > 0.5)[0][:n_modes]
    k = len(real)
    vecs = Y[real].reshape(k, C, d)[:, :N]
    vecs /= np.linalg.norm(vecs.reshape(k, -1), axis=1)[:, None, None]
    n_used = int(np.argmax(b == 0)) + 1 if np.any(b == 0) else m
    return dict(eigenvalues=w[real], modes=vecs, residuals=np.abs(b[m - 1] * S[m - 1, real]),
                n_iter=n_used)


def mode_weights(modes, n_use: int | None = None):
    """Per-cell weight w_i = Σ_{k < n_use} Σ_dof v_{k,i,dof}² of modes (K, N, d) → (N,)."""
    modes = np.asarray(modes)
    return np.sum(modes[: n_use or len(modes)] ** 2, axis=(0, 2))


def softest_modes(frame, params, *, dofs: str = "all", n_modes: int = 4, n_iter: int = 200,
                  seed: int = 0, cells=None, method: str = "fd") -> dict:
    """The softest modes of one frame: `lanczos_lowest` of its `frame_problem`.

    Returns the dict of `lanczos_lowest` plus ``weight`` (N,) (`mode_weights` of all
    n_modes), ``index`` (N,) frame indices of the cells, ``dofs``.
    """
    prob = frame_problem(frame, params, dofs, cells)
    out = lanczos_lowest(prob, params, n_modes, n_iter, seed, method)
    out.update(weight=mode_weights(out["modes"]), index=prob["index"], dofs=dofs)
    return out


def _rank(values, target):
    """1 + number of entries strictly above values[target]; ties count half."""
    v = values[target]
    return 1.0 + np.sum(values > v) + 0.5 * (np.sum(values == v) - 1)


def event_mode_ranks(frames, events, params, *, lag_s: float = 30.0, dofs: str = "out",
                     n_modes: int = 4, n_iter: int = 200, max_frames: int | None = None,
                     ref: str = "t_r", nz_max: float = REORIENT_NZ, method: str = "fd",
                     progress=None) -> dict:
    """Rank of each event's cell in the softest modes of the frame ``lag_s`` before t_r.

    Args:
      frames: list of frame dicts (r, n, l, id, t), the run's frames in order;
      events: `events.reorientation_events` of those frames; params: `Params`;
      lag_s: the frame used is the last one with t ≤ t_ref − lag_s (s);
      ref: "t_r" (the force peak, default) or "t_cross" (first frame with |n_z| > 0.25);
      nz_max: candidates are the surface cells with |n_z| ≤ nz_max there (default
        0.25; a smaller value keeps only cells that have not begun to tilt, which
        takes the trivial predictor "already tilting" out);
      max_frames: analyse at most this many distinct frames (evenly spread over the
        events' frames);
      progress: optional callable(i, n) for a progress display.
    Returns:
      dict of (E,) arrays over the events analysed: ``id``, ``t_r`` (s), ``k`` frame
      index, ``n_cand`` candidates (surface cells with |n_z| ≤ 0.25), ``rank_mode1``
      (softest mode only) and ``rank_modes`` (all n_modes), ``rank_pressure``, and
      ``rank_tilt`` (by |n_z|: a cell already tilting), and ``pct_*`` =
      (rank − ½)/n_cand (uniform on (0, 1) for a random cell); ``lam`` (E, n_modes)
      eigenvalues (pN/μm); plus ``dofs``, ``lag_s``, ``n_modes`` and ``skipped``
      (counts of events not analysed: no frame that early, cell absent, cell not a
      candidate there).
    """
    times = np.asarray([float(f["t"]) for f in frames])
    want = {}
    for e, tr in enumerate(events[ref]):
        k = int(np.searchsorted(times, tr - lag_s + 1e-9, side="right") - 1)
        if k >= 0:
            want.setdefault(k, []).append(e)
    ks = sorted(want)
    if max_frames and len(ks) > max_frames:  # evenly over the run
        ks = [ks[i] for i in np.unique(np.linspace(0, len(ks) - 1, max_frames).round().astype(int))]
    rows = {key: [] for key in ("id", "t_r", "k", "n_cand", "rank_mode1", "rank_modes",
                                "rank_pressure", "rank_tilt", "lam")}
    skipped = {"no_frame": sum(1 for e in range(len(events["id"])) if e not in
                               {x for v in want.values() for x in v}),
               "absent": 0, "not_candidate": 0}
    R = float(params.R)
    for i, k in enumerate(ks):
        if progress is not None:
            progress(i, len(ks))
        fr = frames[k]
        r, n, l = frame_arrays(fr)
        ids = np.asarray(fr.get("id", np.arange(len(l))))
        cand = surface_cells(r, n, l, R) & (np.abs(n[:, 2]) <= nz_max)
        sm = softest_modes(fr, params, dofs=dofs, n_modes=n_modes, n_iter=n_iter, method=method)
        w1 = np.zeros(len(l))
        wk = np.zeros(len(l))
        w1[sm["index"]] = mode_weights(sm["modes"], 1)
        wk[sm["index"]] = sm["weight"]
        pres = cell_contact_forces(fr, params)["pressure"]
        cidx = np.nonzero(cand)[0]
        for e in want[k]:
            hit = np.nonzero(ids == events["id"][e])[0]
            if not len(hit) or not cand[hit[0]]:
                skipped["absent" if not len(hit) else "not_candidate"] += 1
                continue
            t = int(np.nonzero(cidx == hit[0])[0][0])
            rows["id"].append(int(events["id"][e]))
            rows["t_r"].append(float(events["t_r"][e]))
            rows["k"].append(k)
            rows["n_cand"].append(len(cidx))
            rows["rank_mode1"].append(_rank(w1[cidx], t))
            rows["rank_modes"].append(_rank(wk[cidx], t))
            rows["rank_pressure"].append(_rank(pres[cidx], t))
            rows["rank_tilt"].append(_rank(np.abs(n[cidx, 2]), t))
            rows["lam"].append(sm["eigenvalues"])
    out = {key: np.asarray(v, float) for key, v in rows.items()}
    out["lam"] = out["lam"].reshape(-1, n_modes) if len(out["lam"]) else np.zeros((0, n_modes))
    for key in RANKINGS:
        out[f"pct_{key}"] = (out[f"rank_{key}"] - 0.5) / np.maximum(out["n_cand"], 1)
    out.update(dofs=dofs, lag_s=float(lag_s), n_modes=int(n_modes), skipped=skipped, ref=ref,
               nz_max=float(nz_max))
    return out


def rank_summary(ranks: dict, top: float = 0.1) -> dict:
    """Summary of `event_mode_ranks` against a random cell, for each ranking.

    For each of `RANKINGS`: ``mean_pct`` (random: ½), its z-score
    (mean − ½)/√(1/(12E)) (negative: the event cells rank high), ``frac_top``
    (fraction of events in the top ``top`` of the candidates; random: ``top``, up to
    the ½-rank of small candidate sets) and its binomial one-sided p-value.  E events.
    """
    from scipy.stats import binomtest

    E = len(ranks["id"])
    out = {"n_events": E, "top": top, "n_frames": int(len(np.unique(ranks["k"]))) if E else 0}
    for key in RANKINGS:
        pct = np.asarray(ranks[f"pct_{key}"])
        if not E:
            out[key] = None
            continue
        hits = int(np.sum(pct < top))
        out[key] = dict(mean_pct=float(pct.mean()), median_pct=float(np.median(pct)),
                        z=float((pct.mean() - 0.5) / math.sqrt(1.0 / (12.0 * E))),
                        frac_top=hits / E,
                        p_top=float(binomtest(hits, E, top, alternative="greater").pvalue))
    return out
