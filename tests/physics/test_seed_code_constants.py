"""The authors' code's separate constants (issue 14): E_1/E_2 for the cylindrical and
spherical terms of S9, A_1/A_2 for the two terms of S11, and a cell–cell adhesion A_0."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.energy import pair_energy, total_energy
from biofilm_jax.physics.surface import contact_integrals, surface_energy, surface_energy_terms

jax.config.update("jax_enable_x64", True)


def _code_params(params64, **extra):
    """Code units R = 1, E_1 = 1, A_1 = 0.1 (the seed code's), plus ``extra``."""
    return params64.replace(R=jnp.float64(1.0), l0=jnp.float64(1.5), E0=jnp.float64(1.0),
                            E_surface=jnp.float64(1.0), Sigma0=jnp.float64(0.1),
                            **{k: jnp.float64(v) for k, v in extra.items()})


def _cells(z, nz, l):
    nz = np.asarray(nz, float)
    n = np.stack([np.sqrt(1 - nz**2), np.zeros_like(nz), nz], -1)
    r = np.stack([np.zeros_like(nz), np.zeros_like(nz), np.asarray(z, float)], -1)
    return jnp.asarray(r), jnp.asarray(n), jnp.asarray(np.asarray(l, float))


def test_defaults_have_no_extra_leaves(params64):
    assert params64.E_surface_sph is None and params64.Sigma0_sph is None and params64.Sigma0_cc is None
    assert len(jax.tree_util.tree_leaves(params64)) == 9
    assert "E_surface_sph" not in params64.to_dict()


def test_separate_constants_equal_to_the_single_ones_give_the_same_energy(params64):
    r, n, l = _cells([0.75, 0.7, 1.2, 0.9], [0.0, 0.3, 0.8, 1.0], [1.0, 2.0, 3.0, 1.5])
    same = params64.replace(E_surface_sph=params64.E_surface, Sigma0_sph=params64.Sigma0)
    for a, b in zip(surface_energy_terms(r, n, l, params64), surface_energy_terms(r, n, l, same)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-16)
        assert float(jnp.max(jnp.abs(a))) > 0


def test_each_constant_scales_its_own_term(params64):
    """E_el = E_1 cos²θ ∫δ² + (4/3) E_2 R^½ sin²θ ∫δ^{3/2};
    E_ad = −A_1 R^½ cos²θ ∫δ^½ − A_2 πR sin²θ ∫Θ — checked against the integrals."""
    p = _code_params(params64, E_surface_sph=100.0, Sigma0_sph=0.3)
    r, n, l = _cells([0.8, 1.1, 1.5], [0.2, 0.5, 0.9], [2.0, 3.0, 1.0])
    E_el, E_ad = surface_energy_terms(r, n, l, p)
    I = contact_integrals(r[:, 2], n[:, 2], l, 1.0)
    s2 = n[:, 2] ** 2
    np.testing.assert_allclose(E_el, 1.0 * (1 - s2) * I["I2"] + 100.0 * (4 / 3) * s2 * I["I32"], rtol=1e-12)
    np.testing.assert_allclose(E_ad, -(0.1 * (1 - s2) * I["I12"] + 0.3 * math.pi * s2 * I["I0"]), rtol=1e-12)


def test_vertical_cell_is_hertz_with_E2_and_A2(params64):
    """A vertical cell with bottom penetration d: E_el = (8/15) E_2 R^½ d^{5/2} (sphere on
    a plane), E_ad = −A_2 πR d — E_1 and A_1 play no part."""
    R, d = 1.0, 0.05
    for E1, A1 in ((1.0, 0.1), (7.0, 0.4)):
        p = _code_params(params64, E_surface_sph=100.0, Sigma0_sph=0.2).replace(
            E_surface=jnp.float64(E1), Sigma0=jnp.float64(A1))
        r, n, l = _cells([R - d + 1.0], [1.0], [2.0])
        E_el, E_ad = surface_energy_terms(r, n, l, p)
        assert float(E_el[0]) == pytest.approx(8 / 15 * 100.0 * d**2.5, rel=1e-12)
        assert float(E_ad[0]) == pytest.approx(-0.2 * math.pi * R * d, rel=1e-12)


@pytest.mark.parametrize("R", [1.0, 0.8])
def test_rest_height_is_set_by_E1_and_A1_alone(params64, R):
    """The horizontal rest penetration is S13 with E_1, A_1: δ0 = R⁻¹(R² A_1/(4E_1))^{2/3}
    ((A_1/(4E_1))^{2/3} at R = 1, the seed code's), whatever E_2, A_2: ∂E_s/∂z = 0 there
    and E_s is smallest there."""
    base = _code_params(params64).replace(R=jnp.float64(R))
    d0 = (R**2 * 0.1 / 4.0) ** (2 / 3) / R
    assert float(base.delta0) == pytest.approx(d0, rel=1e-13)
    if R == 1.0:
        assert d0 == pytest.approx((0.1 / 4) ** (2 / 3), rel=1e-14)
    for extra in ({}, {"E_surface_sph": 100.0, "Sigma0_sph": 0.1}, {"E_surface_sph": 3.0, "Sigma0_sph": 2.0}):
        p = base.replace(**{k: jnp.float64(v) for k, v in extra.items()})

        def e(z):
            r = jnp.stack([jnp.float64(0.0), jnp.float64(0.0), jnp.asarray(z, jnp.float64)])[None]
            n = jnp.array([[1.0, 0.0, 0.0]])
            return surface_energy(r, n, jnp.array([2.0]), p)[0]

        z0 = R - d0
        assert abs(float(jax.grad(e)(z0))) < 1e-12
        assert float(e(z0)) < min(float(e(z0 - 1e-3)), float(e(z0 + 1e-3)))


def test_cell_cell_adhesion(params64):
    """With A_0 (Sigma0_cc) the pair energy is the Hertz term minus A_0 πR δ; A_0 = 0
    equals no adhesion; apart, 0."""
    p = _code_params(params64)
    ri, rj = jnp.array([0.0, 0.0, 1.0]), jnp.array([0.0, 1.9, 1.0])
    n = jnp.array([1.0, 0.0, 0.0])
    l = jnp.float64(2.0)
    hertz = float(pair_energy(ri, n, l, rj, n, l, p))
    assert hertz == pytest.approx(0.1**2.5, rel=1e-10)
    adh = float(pair_energy(ri, n, l, rj, n, l, p.replace(Sigma0_cc=jnp.float64(0.3))))
    assert adh == pytest.approx(hertz - 0.3 * math.pi * 0.1, rel=1e-10)
    assert float(pair_energy(ri, n, l, rj, n, l, p.replace(Sigma0_cc=jnp.float64(0.0)))) == hertz
    far = rj.at[1].set(2.5)
    assert float(pair_energy(ri, n, l, far, n, l, p.replace(Sigma0_cc=jnp.float64(0.3)))) == 0.0


def test_new_leaves_are_differentiable(params64):
    """Given, the separate constants are ordinary leaves: grad reaches them."""
    p = _code_params(params64, E_surface_sph=100.0, Sigma0_sph=0.1, Sigma0_cc=0.05)
    r = jnp.array([[0.0, 0.0, 0.95], [0.0, 1.9, 1.2]])
    n = jnp.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    l = jnp.array([2.0, 2.0])
    g = jax.grad(lambda q: total_energy(r, n, l, jnp.array([True, True]), q))(p)
    assert float(g.E_surface_sph) > 0 and float(g.Sigma0_sph) < 0 and float(g.Sigma0_cc) < 0
    assert len(jax.tree_util.tree_leaves(p)) == 12
