"""Model parameters of the agent-based model (seed S1–S17, "Choice of parameters").

Units throughout: lengths μm, forces pN, time s.  Hence stresses and
stiffnesses are pN/μm² (= Pa), viscosities pN·s/μm² (= Pa·s), the adhesion
energy density Σ0 is pN/μm (= pN·μm/μm²), energies pN·μm.

`Params` is a frozen pytree: every physical constant is an array leaf, so
``jax.grad`` and ``jax.vmap`` reach all of them.  Derived quantities
(δ0, t_double, ℓ_div) are properties computed from the leaves, so they can
never disagree with them.  The conversions in both directions
(Σ0 ↔ δ0 through S13, ⟨α⟩ ↔ t_double through S5) live here and only here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

__all__ = [
    "Params",
    "default_params",
    "seed_defaults",
    "sigma0_from_delta0",
    "delta0_from_sigma0",
    "alpha_from_t_double",
    "t_double_from_alpha",
    "effective_modulus",
    "MODES",
    "QUASI3D_ETA0_OVER_ETA1",
    "FULL3D_ETA0",
    "default_eta0",
    "SEED_R",
    "SEED_L0",
    "SEED_Y",
    "SEED_NU",
    "SEED_DELTA0_OVER_R",
    "SEED_T_DOUBLE",
    "SEED_ALPHA_SD_REL",
    "SEED_ETA1",
    "OPTIONAL",
]

#: The optional leaves of `Params` (None: the seed's single constants, no leaf).
OPTIONAL = ("E_surface_sph", "Sigma0_sph", "Sigma0_cc")

#: Simulation modes: quasi-3D removes cells that leave the surface, full 3D keeps all.
MODES = ("quasi3d", "full3d")
#: Ambient viscosity of the quasi-3D model, as a fraction of η1 (seed, Supp. Fig. 2 text).
QUASI3D_ETA0_OVER_ETA1 = 1e-2
#: Ambient (biofilm) viscosity of the full 3D model, Pa·s (seed, "Choice of parameters").
FULL3D_ETA0 = 20.0

# The seed's values ("Choice of parameters"); `seed_defaults` and the config loader
# (for keys a config leaves out) read them from here and nowhere else.
#: Cell radius R, μm.
SEED_R = 0.8
#: Newborn cylinder length ℓ0, μm.
SEED_L0 = 1.0
#: Young's modulus Y of a cell, Pa (E0 = Y/(2 − 2ν²)).
SEED_Y = 450.0
#: Poisson ratio ν of a cell.
SEED_NU = 0.49
#: Rest penetration δ0 of a horizontal cell, in units of R (gives Σ0 through S13).
SEED_DELTA0_OVER_R = 0.04
#: Doubling time at the mean growth rate, s (35 min; gives ⟨α⟩ through S5).
SEED_T_DOUBLE = 35.0 * 60.0
#: Standard deviation of α at birth, relative to ⟨α⟩.
SEED_ALPHA_SD_REL = 0.2
#: Surface drag coefficient η1, Pa·s (S15).
SEED_ETA1 = 2.0e5


def effective_modulus(Y, nu):
    """Contact stiffness E0 = Y / (2 − 2ν²) (seed, "Choice of parameters"), Pa."""
    return Y / (2.0 - 2.0 * nu**2)


def sigma0_from_delta0(delta0, R, E_surface):
    """Adhesion energy density Σ0 (pN/μm) giving the rest penetration δ0 (μm).

    Inverts S13, δ0 = R⁻¹ (R² Σ0 / 4E)^{2/3}:  Σ0 = 4 E (R δ0)^{3/2} / R².
    E is the cell–surface stiffness (equal to E0 by default).
    """
    return 4.0 * E_surface * (R * delta0) ** 1.5 / R**2


def delta0_from_sigma0(Sigma0, R, E_surface):
    """Rest penetration δ0 (μm) of a horizontal cell, S13: δ0 = R⁻¹ (R² Σ0 / 4E)^{2/3}."""
    return (R**2 * Sigma0 / (4.0 * E_surface)) ** (2.0 / 3.0) / R


def _division_ratio(R, l0):
    # Volume ratio at division, ℓ: ℓ0 → 2ℓ0 + 2R, through S4:
    # (ℓ_div + 4R/3)/(ℓ0 + 4R/3) = (10R + 6ℓ0)/(4R + 3ℓ0).
    return (10.0 * R + 6.0 * l0) / (4.0 * R + 3.0 * l0)


def _log(x):
    # exact for Python floats (configs, CLI), traceable for arrays
    return math.log(x) if isinstance(x, (int, float)) else jnp.log(x)


def alpha_from_t_double(t_double, R, l0):
    """Mean growth rate ⟨α⟩ (1/s) for a doubling time t_double (s), inverting S5."""
    return _log(_division_ratio(R, l0)) / t_double


def t_double_from_alpha(alpha, R, l0):
    """Doubling time (s) of a cell growing at rate α (1/s), S5."""
    return _log(_division_ratio(R, l0)) / alpha


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """Physical parameters (all array leaves), μm–pN–s units.

    Attributes:
      R: cell radius (μm).
      l0: cylinder length of a newborn cell (μm); division at ℓ_div = 2ℓ0 + 2R.
      E0: cell–cell contact stiffness (Pa = pN/μm²), S6.
      E_surface: cell–surface contact stiffness (Pa), used in S8 (and S13);
        the seed writes E0 for both, the authors' code keeps them separate.
      Sigma0: adhesion energy per contact area (pN/μm), S10.
      eta0: ambient viscosity (Pa·s), S15.
      eta1: surface drag coefficient (Pa·s), S15.
      alpha_mean: mean volume growth rate ⟨α⟩ (1/s), S2.
      alpha_sd: standard deviation of α at birth (1/s).
      E_surface_sph: stiffness of the spherical (sin²θ δ^{3/2}) term of S9 (Pa);
        None (default, no leaf): E_surface, the seed's single constant.  The
        authors' code has E_1 = E_surface = 1 and E_2 = E_surface_sph = 100.
      Sigma0_sph: adhesion energy density of the spherical (πR sin²θ Θ(δ)) term of
        S11 (pN/μm); None (default, no leaf): Sigma0.  (The code's A_2; A_1 is Sigma0.)
      Sigma0_cc: cell–cell adhesion energy density (pN/μm): a pair in contact gains
        −Sigma0_cc·πRδ_ij (the Hertz sphere–plane contact area of S11's spherical
        term); None (default, no leaf): no cell–cell adhesion (the code's A_0 = 0).

    The three optional constants are None unless a config gives them: None is no
    pytree leaf, so the default computation is the seed's, unchanged bit for bit;
    given, they are ordinary array leaves (vmap, grad).
    """

    R: Any
    l0: Any
    E0: Any
    E_surface: Any
    Sigma0: Any
    eta0: Any
    eta1: Any
    alpha_mean: Any
    alpha_sd: Any
    E_surface_sph: Any = None
    Sigma0_sph: Any = None
    Sigma0_cc: Any = None

    # ---- derived quantities (never stored, so never inconsistent) ----
    @property
    def delta0(self):
        """Rest penetration of a horizontal cell (μm), S13."""
        return delta0_from_sigma0(self.Sigma0, self.R, self.E_surface)

    @property
    def t_double(self):
        """Doubling time at the mean growth rate (s), S5."""
        return t_double_from_alpha(self.alpha_mean, self.R, self.l0)

    @property
    def l_div(self):
        """Cylinder length at division (μm): ℓ_div = 2ℓ0 + 2R (seed, after S4)."""
        return 2.0 * self.l0 + 2.0 * self.R

    def replace(self, **changes) -> "Params":
        """A copy with some leaves replaced (values are converted to arrays)."""
        return dataclasses.replace(self, **changes)

    def astype(self, dtype) -> "Params":
        """All leaves as arrays of one floating dtype (e.g. jnp.float32)."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def to_dict(self) -> dict:
        """Resolved parameters and derived quantities as plain Python floats.

        Keys are the ones printed by ``biofilm-jax params --json``
        (μm, pN, s); the optional constants (`OPTIONAL`) only when given.
        """
        out = {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)
               if getattr(self, f.name) is not None}
        out["delta0"] = float(self.delta0)
        out["t_double"] = float(self.t_double)
        out["l_div"] = float(self.l_div)
        return out


def seed_defaults(mode: str = "quasi3d") -> dict:
    """The seed's parameters as plain floats (μm, pN, s); see `default_params`."""
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r} is not allowed: must be one of {MODES}")
    R, l0 = SEED_R, SEED_L0
    E0 = effective_modulus(SEED_Y, SEED_NU)
    eta1 = SEED_ETA1
    alpha = alpha_from_t_double(SEED_T_DOUBLE, R, l0)
    return dict(
        R=R,
        l0=l0,
        E0=E0,
        E_surface=E0,
        Sigma0=sigma0_from_delta0(SEED_DELTA0_OVER_R * R, R, E0),
        eta0=default_eta0(mode, eta1),
        eta1=eta1,
        alpha_mean=alpha,
        alpha_sd=SEED_ALPHA_SD_REL * alpha,
    )


def default_eta0(mode: str, eta1):
    """Ambient viscosity η0 (Pa·s) a mode implies: `FULL3D_ETA0` in full 3D, or
    `QUASI3D_ETA0_OVER_ETA1`·η1 in quasi-3D (seed, "Choice of parameters")."""
    return FULL3D_ETA0 if mode == "full3d" else QUASI3D_ETA0_OVER_ETA1 * eta1


def default_params(mode: str = "quasi3d", dtype=None) -> Params:
    """The seed's parameters ("Choice of parameters"), μm–pN–s.

    R = 0.8 μm, ℓ0 = 1.0 μm, E0 = Y/(2−2ν²) with Y = 450 Pa, ν = 0.49,
    E_surface = E0, Σ0 from δ0 = 0.04 R through S13, ⟨α⟩ from
    t_double = 35 min through S5, s.d.(α) = 0.2⟨α⟩, η1 = 2·10⁵ Pa·s, and
    η0 = 20 Pa·s in full 3D or 10⁻² η1 in quasi-3D.

    Args:
      mode: "quasi3d" or "full3d" (only changes the default η0).
      dtype: leaf dtype; default float64 when x64 is enabled, else float32.
    """
    if dtype is None:
        dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    return Params(**seed_defaults(mode)).astype(dtype)
