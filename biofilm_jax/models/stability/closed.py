r"""The seed's closed forms S13, S36, S37, S40, S42, as printed and corrected.

Expanding the simulator's E_s (S8–S12) to second order about the rest state
(full contact, δ(s) = m − s sin θ, m = R − z) gives ∂²E_s/∂z² = 3Eℓ,
b3 = Eℓ³/4 + 6Eℓδ0² − (2/3)(3π − 1)Σ0Rℓ and, with the pistons'
H_w = diag((ℓ + πR)/R, ℓ³/(12R) + 2Rℓ + πℓ²/4), p_t = b3/H_w,θθ and
p_z = 3EℓR/(ℓ + πR).  S13 is exact (`params.delta0_from_sigma0`, the one source of
δ0); S36 and S40 as printed lose powers of R (they hold for R = 1); S37's b2
counts R twice; S42 is the Σ0 → 0 limit of 2b3δ0/ℓ.  The derivations and the
size of each erratum are in docs/stability.md ("Closed forms: findings").

Every function takes plain scalars or arrays (broadcast together): ℓ, R in μm,
E (the cell–surface stiffness E_surface) in Pa = pN/μm², Σ0 in pN/μm.  Names:
``<quantity>_S<n>`` for one printed equation (corrected), ``..._printed`` for it
as printed, ``<quantity>_closed`` for a closed form the seed does not print.
"""

from __future__ import annotations

import math

from ...params import delta0_from_sigma0

__all__ = ["b3_S40_printed", "b3_S40", "p_t_S36_printed", "p_t_S36", "p_z_closed",
           "p_t_S37_printed", "p_t_S37", "tau_t_S42", "tau_t_closed", "closed_forms"]

_PI = math.pi
_B1 = (144 + 9 * _PI) / (25 + 3 * _PI) ** 2
_B2 = 69 / (25 + 3 * _PI) ** 2


def b3_S40_printed(l, R, E, Sigma0):
    """S40 as printed (pN·μm only if R = 1 μm: not dimensionally consistent)."""
    return (3.0 * E * l**3 - 8.0 * (3 * _PI - 1) * Sigma0 / R * l
            + 9.0 * 2 ** (1 / 3) * R**-2.0 * l * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / 12.0


def b3_S40(l, R, E, Sigma0):
    """S40 corrected: b3 = (3Eℓ³ − 8(3π−1)Σ0Rℓ + 9·2^{1/3}R^{2/3}ℓΣ0^{4/3}E^{−1/3})/12, pN·μm.

    Equivalently Eℓ³/4 + 6Eℓδ0² − (2/3)(3π−1)Σ0Rℓ (module docstring).
    """
    return (3.0 * E * l**3 - 8.0 * (3 * _PI - 1) * Sigma0 * R * l
            + 9.0 * 2 ** (1 / 3) * R ** (2 / 3) * l * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / 12.0


def _s36_den(l, R):
    """S36's denominator ℓ² + 3πℓR + 24R² (μm²; printed right)."""
    return l**2 + 3 * _PI * l * R + 24.0 * R**2


def p_t_S36_printed(l, R, E, Sigma0):
    """S36 as printed (pN/μm only if R = 1 μm: not dimensionally consistent)."""
    return (3.0 * E * l**2 * R - 8.0 * (3 * _PI - 1) * Sigma0
            + 9.0 * 2 ** (1 / 3) / R * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / _s36_den(l, R)


def p_t_S36(l, R, E, Sigma0):
    """S36 corrected (pN/μm): (3Eℓ²R − 8(3π−1)Σ0R² + 9·2^{1/3}R^{5/3}Σ0^{4/3}E^{−1/3})
    / (ℓ² + 3πℓR + 24R²) = 12R b3/(ℓ(ℓ² + 3πℓR + 24R²))."""
    return (3.0 * E * l**2 * R - 8.0 * (3 * _PI - 1) * Sigma0 * R**2
            + 9.0 * 2 ** (1 / 3) * R ** (5 / 3) * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / _s36_den(l, R)


def p_z_closed(l, R, E):
    """Threshold of S35's vertical mode, p_z = 3EℓR/(ℓ + πR) (pN/μm): 3Eℓ / H_w,zz."""
    return 3.0 * E * l * R / (l + _PI * R)


def p_t_S37_printed(l, R, E):
    """S37 as printed: E(b1ℓ − b2R) with b2 = 69R/(25+3π)² (R counted twice; pN/μm
    only if R = 1 μm)."""
    return E * (_B1 * l - (_B2 * R) * R)


def p_t_S37(l, R, E):
    """S37 corrected: p_t ≈ E(b1ℓ − b2R), b1 = (144+9π)/(25+3π)², b2 = 69/(25+3π)²
    (pN/μm): the tangent at ℓ = R of S36 in the limit Σ0 → 0."""
    return E * (_B1 * l - _B2 * R)


def tau_t_S42(l, R, E, Sigma0):
    """S42 as printed, τ_t = δ0Eℓ²/2 (pN·μm), δ0 from S13: the Σ0 → 0 limit of 2b3δ0/ℓ."""
    return delta0_from_sigma0(Sigma0, R, E) * E * l**2 / 2.0


def tau_t_closed(l, R, E, Sigma0):
    """τ_t = 2 b3 δ0/ℓ (S39–S41) with the corrected S40 and S13 (pN·μm)."""
    return 2.0 * b3_S40(l, R, E, Sigma0) * delta0_from_sigma0(Sigma0, R, E) / l


def closed_forms(l, params):
    """All closed forms at length ℓ (μm, scalar or array) for `params` (E = E_surface).

    Returns a dict of arrays (ℓ's shape, or scalars): ``delta0_S13`` (μm),
    ``p_t_S36_printed``, ``p_t_S36``, ``p_z``, ``p_t_S37_printed``, ``p_t_S37``
    (pN/μm), ``b3_S40_printed``, ``b3_S40``, ``tau_t_S42``, ``tau_t`` (pN·μm).
    """
    R, E, S = params.R, params.E_surface, params.Sigma0
    return {
        "delta0_S13": delta0_from_sigma0(S, R, E),
        "p_t_S36_printed": p_t_S36_printed(l, R, E, S),
        "p_t_S36": p_t_S36(l, R, E, S),
        "p_z": p_z_closed(l, R, E),
        "p_t_S37_printed": p_t_S37_printed(l, R, E),
        "p_t_S37": p_t_S37(l, R, E),
        "b3_S40_printed": b3_S40_printed(l, R, E, S),
        "b3_S40": b3_S40(l, R, E, S),
        "tau_t_S42": tau_t_S42(l, R, E, S),
        "tau_t": tau_t_closed(l, R, E, S),
    }
