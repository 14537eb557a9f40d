"""Time-stepping schemes of the mechanics, as types (after diffrax's solvers).

The mechanics of S14–S17 are overdamped: M(q) q̇ = f(q), with f the generalized
forces of the energy S16 (``jax.grad``), M the friction of S15 and |n| = 1 kept by
`mobility.advance_orientation`.  A scheme advances the cells' (r, n) over one step dt
of the colony (growth and division are done by `colony.colony_step` after it):

  `Euler`         explicit Euler, Δq = dt·q̇ — first order; stable only for dt below
                  ~2× the fastest relaxation time (η0/(3E0) per cell on the surface:
                  22.5 ms at η0 = 20 Pa·s, 2.3 s in quasi-3D).
  `SemiImplicit`  block-Jacobi linearly implicit Euler, (M/dt + D) Δq = f, with D ≥ 0
                  the per-cell stiffness blocks (`physics.stiffness`): the stiff per-cell
                  modes (height, tilt, a cell against its own contacts) are implicit,
                  so dt is set by accuracy, not by the fastest mode — first order.
  `Extrapolated`  `SemiImplicit` over dt and over two halves of dt, Richardson-
                  extrapolated, 2 q_{dt/2,dt/2} − q_dt: second order at a fixed step, two
                  force/stiffness evaluations and three block solves per step.
  `Adaptive`      error-controlled substeps of `SemiImplicit` by step doubling with
                  Richardson extrapolation (second order), tolerance in units of R.

Each is a frozen (hashable) dataclass — a static argument of the jitted step, so a
change of scheme or tolerance recompiles — with ``order`` and one method,
``advance(cells, ps, params, dt, h) -> Advance``.  Adding a scheme means adding one
class here and its name to `SCHEMES`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp

from ..physics.mobility import advance_orientation, friction_coefficients, implicit_solve, velocities
from ..physics.pair_sums import contact_terms
from ..physics.stiffness import packed_stiffness, surface_forces_and_hessian
from .contacts import centre_line_move
from .state import CellState

__all__ = ["Scheme", "Euler", "SemiImplicit", "Extrapolated", "Adaptive", "SCHEMES", "scheme_named", "Advance",
           "mechanics_forces", "limit_step"]


class Advance(NamedTuple):
    """What a scheme returns for one colony step.

    r, n: (N, 3) new centres (μm) and unit orientations; ps: the pair source, kept up
    to date; move: (N,) the largest displacement of any point of each cell in the step
    (μm, 0 for empty slots); h: the substep to try next (s; `Adaptive` only, else the
    input); n_attempts: int32 substeps tried (accepted + rejected); failed: bool, the
    tolerance was not reached within the allowed substeps.
    """

    r: Any
    n: Any
    ps: Any
    move: Any
    h: Any
    n_attempts: Any
    failed: Any


def mechanics_forces(cells: CellState, pairs, params, stiffness: bool = True):
    """Forces of S16 and (optionally) the implicit schemes' stiffness terms, in one pass.

    The pairs are gathered and their closest points found once (`pair_sums.contact_terms`),
    and serve both the contact forces (``jax.grad`` of `energy.contact_energy`)
    and the Gauss–Newton blocks with the near-parallel kink term (`stiffness.contact_kink_sums`:
    a secant stiffness for the torque jump where the closest point of two near-parallel
    cells moves from one end of their overlap to the other, which made vertical
    neighbours chatter at dt = 2 s; docs/chatter.md); the surface forces and their (z, n_z)
    Hessian come from one forward-over-reverse pass (`stiffness.surface_forces_and_hessian`).
    F, G equal `energy.generalized_forces` (tests).

    Returns (F, G, S, surface) with F (N, 3) pN, G (N, 3) pN·μm; S (N, 3, 6) packed
    contact blocks and surface = (h_zz, h_zn, h_nn), or None for both if not ``stiffness``.
    """
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    gr, gn, S = contact_terms(r, n, l, alive, params, pairs, stiffness=stiffness)
    Fz, Gz, hzz, hzn, hnn = surface_forces_and_hessian(r, n, l, params)
    F = (-gr).at[:, 2].add(jnp.where(alive, Fz, 0.0))
    G = (-gn).at[:, 2].add(jnp.where(alive, Gz, 0.0))
    if not stiffness:
        return F, G, None, None
    return F, G, S, (hzz, hzn, hnn)


class _Terms(NamedTuple):
    """What a step needs from the state: forces F, G, friction K, stiffness S and
    surface blocks (None for `Euler`), and the |n| = 1 curvature kappa = max(n·G, 0)."""

    F: Any
    G: Any
    K: Any
    S: Any
    surface: Any
    kappa: Any


def _terms(cells: CellState, pairs, params, stiffness: bool, noise=None) -> _Terms:
    F, G, S, surface = mechanics_forces(cells, pairs, params, stiffness=stiffness)
    if noise is not None:  # a random generalized force on n (`colony.StepOptions.torque_noise`)
        G = G + noise
    K = friction_coefficients(cells.r, cells.n, cells.l, params)
    kappa = jnp.maximum(jnp.sum(cells.n * G, -1), 0.0)  # curvature of |n| = 1
    return _Terms(F, G, K, S, surface, kappa)


def _moved(cells: CellState, dr, dn):
    """(r, n, move) after displacements (dr, dn) of the live cells."""
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    live = alive[:, None]
    r = jnp.where(live, r + dr, r)
    n = jnp.where(live, advance_orientation(n, dn, 1.0), n)
    return r, n, jnp.where(alive, centre_line_move(dr, dn, l), 0.0)


class Scheme:
    """A time-stepping scheme of the mechanics (base class; see the module docstring)."""

    name: ClassVar[str]
    order: ClassVar[int]

    def advance(self, cells: CellState, ps, params, dt, h, noise=None) -> Advance:
        """Advance the live cells over dt (s); ``ps`` supplies the pairs and is refreshed
        (re-pruned when needed) before each force evaluation; h is the `Adaptive` substep;
        ``noise``: None, or an (N, 3) generalized force added to G over the whole step."""
        ps, pairs = ps.refresh(cells, params)
        r, n, move = self.displace(cells, pairs, params, dt, noise)
        return Advance(r, n, ps, move, h, jnp.int32(1), jnp.asarray(False))

    def displace(self, cells: CellState, pairs, params, dt, noise=None):
        """(r, n, move) after one step of dt on the given pairs."""
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class Euler(Scheme):
    """Explicit Euler, Δq = dt·q̇(q) (S17 velocities); first order, conditionally stable."""

    name: ClassVar[str] = "euler"
    order: ClassVar[int] = 1

    def displace(self, cells, pairs, params, dt, noise=None):
        t = _terms(cells, pairs, params, stiffness=False, noise=noise)
        rdot, ndot = velocities(t.F, t.G, cells.n, t.K)
        return _moved(cells, dt * rdot, dt * ndot)


@dataclasses.dataclass(frozen=True)
class SemiImplicit(Scheme):
    """Block-Jacobi linearly implicit Euler, (M/dt + D) Δq = f; first order, stiff-capable."""

    name: ClassVar[str] = "semi_implicit"
    order: ClassVar[int] = 1

    def displace(self, cells, pairs, params, dt, noise=None):
        return self.displace_with(cells, _terms(cells, pairs, params, stiffness=True, noise=noise), dt)

    @staticmethod
    def displace_with(cells, t: _Terms, dt):
        """The step of dt from terms already evaluated at ``cells`` (shared by substeps)."""
        dr, dn = implicit_solve(t.F, t.G, cells.n, t.K, packed_stiffness(t.S, t.surface, t.kappa), dt,
                                cells.alive)
        return _moved(cells, dr, dn)


def _extrapolate(cells: CellState, coarse, fine):
    """(r, n) = 2·fine − coarse for the live cells, n renormalised (Richardson, order 1 → 2);
    ``coarse``, ``fine``: (r, n) of one step of dt and of two steps of dt/2."""
    live = cells.alive[:, None]
    r = jnp.where(live, 2.0 * fine[0] - coarse[0], cells.r)
    n = 2.0 * fine[1] - coarse[1]
    n = jnp.where(live, n / jnp.linalg.norm(jnp.where(live, n, 1.0), axis=-1, keepdims=True), cells.n)
    return r, n


@dataclasses.dataclass(frozen=True)
class Extrapolated(Scheme):
    """Richardson-extrapolated linearly implicit Euler at a fixed step; second order.

    One `SemiImplicit` step of dt gives q_dt, two of dt/2 give q_{dt/2,dt/2} (the first
    of them shares the force/stiffness evaluation of the step of dt); the result is
    2 q_{dt/2,dt/2} − q_dt.  The linearly implicit step's local error is C(q) dt² + O(dt³)
    for any smooth stiffness approximation D (its error has an expansion in dt, the
    basis of extrapolation methods such as LIMEX), so the combination cancels the dt²
    term: local error O(dt³), global O(dt²) — checked against a converged reference
    by the fitted slope of log error against log dt (tests).  It is `Adaptive`'s
    attempt without the error control, at the cost of about two semi-implicit steps.
    Its stability function on a linear mode with the exact stiffness, R(z) =
    2/(1 − z/2)² − 1/(1 − z), z = −k dt/m, lies in (0, 1) for every z < 0 and → 0 as
    z → −∞ (stiff modes are damped, not amplified).
    """

    name: ClassVar[str] = "extrapolated"
    order: ClassVar[int] = 2

    def advance(self, cells, ps, params, dt, h, noise=None) -> Advance:
        ps, pairs = ps.refresh(cells, params)
        terms = _terms(cells, pairs, params, stiffness=True, noise=noise)  # shared by dt and dt/2
        r1, n1, _ = SemiImplicit.displace_with(cells, terms, dt)
        rh, nh, _ = SemiImplicit.displace_with(cells, terms, 0.5 * dt)
        mid = cells.replace(r=rh, n=nh)
        ps, pairs = ps.refresh(mid, params)  # the list stays valid for the half-step state
        r2, n2, _ = SemiImplicit().displace(mid, pairs, params, 0.5 * dt, noise)
        r, n = _extrapolate(cells, (r1, n1), (r2, n2))
        move = jnp.where(cells.alive, centre_line_move(r - cells.r, n - cells.n, cells.l), 0.0)
        return Advance(r, n, ps, move, h, jnp.int32(1), jnp.asarray(False))

    def displace(self, cells, pairs, params, dt, noise=None):
        raise TypeError("Extrapolated refreshes the pairs at its half step: call advance(), not displace()")


@dataclasses.dataclass(frozen=True)
class Adaptive(Scheme):
    """Error-controlled substeps of `SemiImplicit` (step doubling, Richardson); second order.

    Each attempt of size h takes one semi-implicit step of h and two of h/2 (the h and
    the first h/2 share one force/stiffness evaluation); their difference estimates the
    local error of the (first-order) half-step result, err = max over cells of
    |Δr| + (ℓ/2)|Δn|, in units of R.  If err ≤ tol the attempt is accepted with the
    extrapolated, second-order value 2·q_{h/2} − q_h; the next h is 0.9 h √(tol/err)
    (the error of the extrapolation is not what is controlled, so this is
    conservative), clipped to [0.2h, 2h] and to what is left of dt.  The authors of the
    seed used RKF45 with an absolute tolerance of 1e-4 R, held to the explicit
    stability limit; here the stiff per-cell modes are implicit, so h follows the
    accuracy.  The pair source is refreshed before every attempt.

    Attributes:
      tol: local error tolerance, in units of R.
      max_substeps: attempts per colony step before giving up (then ``failed``).
    """

    tol: float = 1e-3
    max_substeps: int = 1000
    name: ClassVar[str] = "adaptive"
    order: ClassVar[int] = 2

    def advance(self, cells, ps, params, dt, h, noise=None) -> Advance:
        R, c0 = params.R, cells
        implicit = SemiImplicit()

        def cond(st):
            r, n, ps, t_done, h, k, move = st
            return (t_done < dt * (1 - 1e-9)) & (k < self.max_substeps)

        def body(st):
            r, n, ps, t_done, h, k, move = st
            h = jnp.minimum(h, dt - t_done)
            c = c0.replace(r=r, n=n)
            ps, pairs = ps.refresh(c, params)
            terms = _terms(c, pairs, params, stiffness=True, noise=noise)  # shared by h and h/2
            r1, n1, _ = implicit.displace_with(c, terms, h)
            rh, nh, _ = implicit.displace_with(c, terms, 0.5 * h)
            r2, n2, _ = implicit.displace(c.replace(r=rh, n=nh), pairs, params, 0.5 * h, noise)
            err_cell = centre_line_move(r2 - r1, n2 - n1, c0.l)
            err = jnp.max(jnp.where(c0.alive, err_cell, 0.0)) / R
            ok = err <= self.tol
            r_new, n_new = _extrapolate(c, (r1, n1), (r2, n2))
            step_move = jnp.where(ok & c0.alive, centre_line_move(r_new - r, n_new - n, c0.l), 0.0)
            factor = jnp.clip(0.9 * jnp.sqrt(self.tol / jnp.maximum(err, 1e-30)), 0.2, 2.0)
            r = jnp.where(ok, r_new, r)
            n = jnp.where(ok, n_new, n)
            t_done = jnp.where(ok, t_done + h, t_done)
            return r, n, ps, t_done, h * factor, k + 1, move + step_move

        zero = jnp.zeros((), c0.r.dtype)
        r, n, ps, t_done, h, k, move = jax.lax.while_loop(
            cond, body, (c0.r, c0.n, ps, zero, jnp.minimum(h, dt), jnp.int32(0), jnp.zeros_like(c0.l)))
        return Advance(r, n, ps, move, h, k, t_done < dt * (1 - 1e-9))

    def displace(self, cells, pairs, params, dt, noise=None):
        raise TypeError("Adaptive takes substeps of its own: call advance(), not displace()")


def limit_step(cells: CellState, adv: Advance, max_move):
    """A per-cell trust region on a step (`StepOptions.max_step`, ``run.max_step_R``).

    A live cell whose step moved a point of its centre line farther than ``max_move``
    (μm; `contacts.centre_line_move`) takes the fraction s = max_move/move of that step
    instead: r + s·Δr, and p = n + s·Δn renormalised.  Its move is recomputed exactly and
    is at most max_move / cos(θ/2), θ the angle the scheme's step turned n through
    (|n' − n| ≤ |p − n|/|p| and |p| ≥ cos(θ/2): 1 + θ²/8 for a small turn; tests).
    Every other cell keeps the scheme's (r, n) bit for bit.  A linearly implicit step is only as good as its linearization, and what
    it leaves explicit (a clipped concave (z, n_z) surface mode, docs/coupled.md; the
    near-parallel closest-point jump of S6 and the φ'∇²δ curvature of the contacts) has
    almost no friction at η0/η1 ≤ 1e-4: there the step flings a lifted cell microns, or
    makes a near-vertical cell oscillate with period 2 and an amplitude ∝ dt/η0
    (docs/stress.md).  The limit bounds such a step — a snap is spread over a few dt, an
    oscillation is kept at max_move — but does not remove it, and the limited run's
    statistics are biased (docs/stress.md).  Returns (Advance, n_limited) with
    n_limited the int32 number of cells limited in this step.
    """
    dr, dn = adv.r - cells.r, adv.n - cells.n
    limited = cells.alive & (adv.move > max_move)
    s = jnp.where(limited, max_move / jnp.where(limited, adv.move, 1.0), 1.0)[:, None]
    n_lim = cells.n + s * dn
    n_lim = n_lim / jnp.linalg.norm(n_lim, axis=-1, keepdims=True)
    lim = limited[:, None]
    r = jnp.where(lim, cells.r + s * dr, adv.r)
    n = jnp.where(lim, n_lim, adv.n)
    move = jnp.where(limited, centre_line_move(r - cells.r, n - cells.n, cells.l), adv.move)
    return adv._replace(r=r, n=n, move=move), jnp.sum(limited, dtype=jnp.int32)


#: The schemes by the name a config gives (`run.scheme`).
SCHEMES = {cls.name: cls for cls in (SemiImplicit, Euler, Extrapolated, Adaptive)}


def scheme_named(name: str, **options) -> Scheme:
    """The scheme object for a config's ``run.scheme`` name; ``options`` are its fields
    (``tol``, ``max_substeps`` for "adaptive"; ignored by the others)."""
    if name not in SCHEMES:
        raise ValueError(f"scheme = {name!r} is not allowed: must be one of {sorted(SCHEMES)}")
    cls = SCHEMES[name]
    fields = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in options.items() if k in fields})
