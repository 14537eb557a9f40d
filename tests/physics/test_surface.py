"""Cell–surface interaction S7–S13 against independent closed forms.

Oracles used here (none shares code with `biofilm_jax.physics.surface`):
* the antiderivative formula  ∫_{−ℓ/2}^{ℓ/2} max(δ(s),0)^k ds
  = [G(δ(−ℓ/2)) − G(δ(ℓ/2))] / n_z with G(x) = max(x,0)^{k+1}/(k+1),
  exact for δ(s) = (R − z) − s n_z and n_z ≠ 0 (evaluated in numpy float64);
* a brute-force midpoint rule on 2·10⁶ points (for n_z → 0);
* Hertz's sphere–plane and the cylinder–plane laws, derived in the tests.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.sim.integrate import relax
from biofilm_jax.params import default_params
from biofilm_jax.physics.surface import area_moments, contact_integrals, surface_energy_terms

from conftest import rtol_for

R = 0.8


def antiderivative_integral(z, nz, l, k):
    """Exact ∫ max(δ,0)^k ds for n_z ≠ 0 (see module docstring)."""
    G = lambda x: np.maximum(x, 0.0) ** (k + 1) / (k + 1)  # noqa: E731
    d_minus = (R - z) + nz * l / 2  # δ at s = −ℓ/2
    d_plus = (R - z) - nz * l / 2
    return (G(d_minus) - G(d_plus)) / nz


def theta_moment(z, nz, l, j):
    """Exact ∫ Θ(δ) s^j ds: the contact set is s < (R − z)/n_z (n_z > 0), clipped."""
    if nz == 0:
        a, b = (-l / 2, l / 2) if R - z > 0 else (0.0, 0.0)
    else:
        s_star = (R - z) / nz
        a, b = (-l / 2, min(l / 2, s_star)) if nz > 0 else (max(-l / 2, s_star), l / 2)
        b = max(a, b)
    return (b ** (j + 1) - a ** (j + 1)) / (j + 1)


def brute_force(z, nz, l, k, j=0, n=2_000_000):
    s = (np.arange(n) + 0.5) / n * l - l / 2
    d = R - (z + s * nz)
    f = np.where(d > 0, np.maximum(d, 0) ** k if k else 1.0, 0.0)
    return np.sum(f * s**j) * (l / n)


CASES = [  # (z, n_z, ℓ): full contact, partial contact, barely touching, no contact
    (0.77, 0.0, 1.0),
    (0.768, 0.02, 1.3),
    (0.75, 0.2, 2.0),
    (1.2, -0.6, 2.6),
    (0.79, 0.3, 0.5),
    (1.55, 0.95, 2.0),
    (0.5, 1.0, 1.0),
    (0.81, 0.5, 0.1),
    (0.9, 0.0, 1.0),
]


@pytest.mark.parametrize("z,nz,l", CASES)
def test_contact_integrals_exact(z, nz, l, dtype):
    I = contact_integrals(jnp.asarray(z, dtype), jnp.asarray(nz, dtype), jnp.asarray(l, dtype),
                          jnp.asarray(R, dtype))
    rt = rtol_for(dtype)
    for key, k in (("I2", 2.0), ("I32", 1.5), ("I12", 0.5), ("I0", 0.0)):
        assert I[key].dtype == dtype
        if abs(nz) > 1e-3:
            want = antiderivative_integral(z, nz, l, k)
        else:
            want = brute_force(z, nz, l, k)
        assert float(I[key]) == pytest.approx(want, rel=max(rt, 1e-9 if nz == 0 else rt), abs=1e-12)


@pytest.mark.parametrize("z,nz,l", CASES)
def test_area_moments_exact(z, nz, l):
    """∫ a(s) s^j ds (S11) for j = 0,1,2: the δ^{1/2} part against a brute-force
    midpoint rule (error O(h^{3/2}) at the contact edge), the Θ part exactly."""
    n = np.array([np.sqrt(1 - nz**2), 0.0, nz])
    M = np.asarray(area_moments(jnp.array([[0.0, 0.0, z]]), jnp.array([n]), jnp.array([l]), R))[0]
    for j in range(3):
        want = (math.sqrt(R) * (1 - nz**2) * brute_force(z, nz, l, 0.5, j)
                + math.pi * R * nz**2 * theta_moment(z, nz, l, j))
        assert M[j] == pytest.approx(want, rel=1e-6, abs=1e-10)


def test_near_horizontal_no_division_by_zero(dtype):
    """n_z → 0 is continuous and finite, value and gradient (no 1/n_z)."""
    z, l = jnp.asarray(0.77, dtype), jnp.asarray(1.0, dtype)
    f = lambda nz: contact_integrals(z, nz, l, jnp.asarray(R, dtype))["I12"]  # noqa: E731
    vals = [float(f(jnp.asarray(v, dtype))) for v in (0.0, 1e-8, 1e-5, -1e-5)]
    assert np.allclose(vals, vals[0], rtol=1e-5)
    for v in (0.0, 1e-30, 1e-8):
        g = jax.grad(f)(jnp.asarray(v, dtype))
        assert np.isfinite(float(g))


def _cell(z, n, l, dtype):
    return (jnp.asarray([[0.0, 0.0, z]], dtype), jnp.asarray([n], dtype), jnp.asarray([l], dtype))


def test_vertical_cell_is_hertz_sphere_plane(dtype):
    """Vertical cell, bottom cap penetration d = R − (z − ℓ/2): S9 with sin²θ = 1 gives
    ∫_0^d (4/3) δ^{3/2} dδ = (8/15) d^{5/2}, so E_el = (8/15) E R^{1/2} d^{5/2} and the
    normal force (4/3) E R^{1/2} d^{3/2}: Hertz's sphere–plane law with E* = E.  The
    contact area of S11 is π R d (= π a², a² = R d, the Hertz contact radius)."""
    p = default_params("full3d", dtype=dtype)
    l, d = 1.5, 0.1
    z = R + l / 2 - d
    r, n, ll = _cell(z, [0.0, 0.0, 1.0], l, dtype)
    E_el, E_ad = surface_energy_terms(r, n, ll, p)
    E = float(p.E_surface)
    rt = rtol_for(dtype)
    assert float(E_el[0]) == pytest.approx(8 / 15 * E * math.sqrt(R) * d**2.5, rel=rt)
    assert float(E_ad[0]) == pytest.approx(-float(p.Sigma0) * math.pi * R * d, rel=rt)
    fz = -jax.grad(lambda zz: surface_energy_terms(r.at[0, 2].set(zz), n, ll, p)[0][0])(r[0, 2])
    assert float(fz) == pytest.approx(4 / 3 * E * math.sqrt(R) * d**1.5, rel=rt)


def test_horizontal_cell_is_cylinder_plane(dtype):
    """Horizontal cell, uniform penetration δ: S9 gives ∫ R^{-1/2} δ² ds, E_el = E ℓ δ²,
    a load linear in δ and proportional to ℓ, F = 2 E ℓ δ (cylinder on a plane: no
    δ^{3/2} stiffening; the seed's prefactor 2E replaces Hertz's πE*/4), and the
    contact area ℓ √(R δ) of S11."""
    p = default_params("full3d", dtype=dtype)
    l, delta = 2.0, 0.05
    r, n, ll = _cell(R - delta, [1.0, 0.0, 0.0], l, dtype)
    E_el, E_ad = surface_energy_terms(r, n, ll, p)
    E = float(p.E_surface)
    rt = rtol_for(dtype)
    assert float(E_el[0]) == pytest.approx(E * l * delta**2, rel=rt)
    assert float(E_ad[0]) == pytest.approx(-float(p.Sigma0) * l * math.sqrt(R * delta), rel=rt)
    fz = -jax.grad(lambda zz: surface_energy_terms(r.at[0, 2].set(zz), n, ll, p)[0][0])(r[0, 2])
    assert float(fz) == pytest.approx(2 * E * l * delta, rel=rt)


def test_s13_default_penetration():
    """δ0 = 0.04 R = 0.032 μm with the seed's defaults (S13 inverted for Σ0)."""
    p = default_params("full3d", dtype=jnp.float64)
    assert float(p.delta0) == pytest.approx(0.032, rel=1e-12)


def test_horizontal_cell_relaxes_to_delta0(dtype):
    """E(δ) = E ℓ δ² − Σ0 ℓ R^{1/2} δ^{1/2} (θ = 0); dE/dδ = 0 ⇔ δ^{3/2} = Σ0 R^{1/2}/(4E),
    i.e. δ = R^{1/3}(Σ0/4E)^{2/3} = R⁻¹(R²Σ0/4E)^{2/3}, which is S13 (0.032 μm).
    The overdamped dynamics, started 0.01 μm deep, must end there, still horizontal."""
    p = default_params("full3d", dtype=dtype)
    r, n, l = _cell(R - 0.01, [1.0, 0.0, 0.0], 1.0, dtype)
    alive = jnp.array([True])
    r2, n2 = relax(r, n, l, alive, p, t_end=1.0, dt=1e-3)
    assert r2.dtype == dtype
    delta = R - float(r2[0, 2])
    assert delta == pytest.approx(0.032, rel=rtol_for(dtype, loose=True) * 0.1)
    assert abs(float(n2[0, 2])) < 1e-6


def test_vertical_cell_relaxes_to_its_rest_penetration(dtype):
    """Vertical cell: E(d) = (8/15) E R^{1/2} d^{5/2} − Σ0 π R d (sphere cap, area πRd).
    dE/dd = 0 ⇔ d^{3/2} = 3π Σ0/(4E R^{-1/2}) ⇒ d_v = (3π)^{2/3} δ0 = 0.14278 μm
    (using Σ0 R^{1/2}/(4E) = δ0^{3/2} from S13).  Valid while d_v < ℓ."""
    p = default_params("full3d", dtype=dtype)
    l = 1.0
    r, n, ll = _cell(R + l / 2 - 0.05, [0.0, 0.0, 1.0], l, dtype)
    # slowest mode: τ = η0 ℓ / (2 E R^{1/2} d^{1/2}) ≈ 0.1 s, so 3 s ≈ 30 τ
    r2, n2 = relax(r, n, ll, jnp.array([True]), p, t_end=3.0, dt=2e-3)
    d = R - (float(r2[0, 2]) - l / 2)
    d_v = (3 * math.pi) ** (2 / 3) * 0.032
    assert d_v == pytest.approx(0.142779, rel=1e-5)
    assert d == pytest.approx(d_v, rel=rtol_for(dtype, loose=True) * 0.1)
    assert float(n2[0, 2]) == pytest.approx(1.0, abs=1e-6)


def test_detached_cell_feels_nothing(dtype):
    p = default_params("full3d", dtype=dtype)
    r, n, l = _cell(R + 0.6, [0.6, 0.0, 0.8], 1.0, dtype)  # lowest point z − 0.4 > R
    E_el, E_ad = surface_energy_terms(r, n, l, p)
    assert float(E_el[0]) == 0.0 and float(E_ad[0]) == 0.0
    g = jax.grad(lambda rr: jnp.sum(sum(surface_energy_terms(rr, n, l, p))))(r)
    assert np.all(np.asarray(g) == 0.0)


def test_gradient_with_an_end_exactly_at_the_surface():
    """An end exactly at δ = 0 (R = 0.5, z = 0.25, ℓ = 1, n_z = 0.5: δ(+ℓ/2) = 0 in exact
    arithmetic).  The Θ term of S11 makes E_s kinked there (the contact length stops
    changing once the whole segment is in contact), so the gradient must equal one
    of the one-sided slopes — here the lifted-end (partial-contact) one, z → z + h."""
    from biofilm_jax.params import Params

    p = Params(R=0.5, l0=1.0, E0=300.0, E_surface=300.0, Sigma0=8.0, eta0=20.0, eta1=2e5,
               alpha_mean=1e-4, alpha_sd=0.0)
    n = jnp.array([[np.sqrt(0.75), 0.0, 0.5]])
    l = jnp.array([1.0])
    E = lambda z: float(jnp.sum(sum(surface_energy_terms(jnp.array([[0.0, 0.0, z]]), n, l, p))))  # noqa: E731
    g = jax.grad(lambda z: jnp.sum(sum(surface_energy_terms(jnp.stack([0.0 * z, 0.0 * z, z])[None], n, l, p))))(
        jnp.float64(0.25))
    h = 1e-7
    up, down = (E(0.25 + h) - E(0.25)) / h, (E(0.25) - E(0.25 - h)) / h
    assert abs(up - down) > 1e-3 * abs(up)  # it is a kink
    assert float(g) == pytest.approx(up, rel=1e-5)
