"""Microscopic coefficient of normal restitution of viscoelastic spheres, Eq. (9).

The coefficient of normal restitution of a viscoelastic sphere hitting a plane at
normal speed ``v`` depends on ``v`` only through the scaled speed

    v* = beta**(1/2) * v**(1/10),

and is known as a convergent series ``eps = 1 + sum_k h_k v*^k`` (Schwager & Pöschel 2008).
Müller & Pöschel (2011) give Padé approximants of that series:

* [1/4]  (seed paper Eq. (9))::

      eps = (1 + c1 v*) / (1 + b1 v* + b2 v*^2 + b3 v*^3 + b4 v*^4)

  with c1 = b1 = 0.501086, b2 = 1.15345, b3 = 0.577977, b4 = 0.532178;
* [3/6] (same paper), accurate to larger v*::

      eps = (1 + 1.07232 v* + 0.574198 v*^2 + 0.141552 v*^3)
            / (1 + 1.07232 v* + 1.72765 v*^2 + 1.37842 v*^3 + 1.19449 v*^4
               + 0.467273 v*^5 + 0.235585 v*^6).

Small-v check (derived here): because the linear coefficients of numerator and
denominator are equal, ``eps = 1 - (b2 - 0) v*^2 + O(v*^3) = 1 - 1.15345 beta v^(1/5)``
for [1/4], and ``1 - (1.72765 - 0.574198) v*^2 = 1 - 1.153452 beta v^(1/5)`` for [3/6]:
both reproduce the leading term ``1 - C1 beta v^(1/5)``, C1 = 1.15345, of the exact series.

Large-v behaviour: [1/4] decays as ``c1/(b4 v*^3)``, [3/6] as ``0.141552/(0.235585 v*^3)``.
Both are evaluated in ``1/v*`` when ``v* > 1`` so that ``v -> inf`` gives 0, never NaN.

Units: ``v`` in m/s, ``beta`` in s^(1/5) m^(-1/5) (so that ``beta v^(1/5)`` is
dimensionless). Negative speeds are treated as speeds, ``eps(v) = eps(|v|)``: the COR
is a function of the normal impact *speed*; the sign convention of the caller's
normal vector must not change it.

References
----------
Seed paper (Gunkelmann et al.), Eq. (9).
P. Müller and T. Pöschel, Phys. Rev. E 84, 021302 (2011).
T. Schwager and T. Pöschel, Phys. Rev. E 78, 051304 (2008).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.constants import C1_SERIES as C1_SERIES  # re-exported: model.cor.C1_SERIES
from model.constants import (
    PADE14_DEN,
    PADE14_NUM,
    PADE36_DEN,
    PADE36_NUM,
    PAPER_BETA,
)
from model.errors import ParameterError

BETA_DEFAULT = PAPER_BETA  # the default of every ``beta`` argument (model.constants)

# the coefficients as scalars, for the njit kernels (model.constants)
_C1 = PADE14_NUM[1]
_B1, _B2, _B3, _B4 = PADE14_DEN[1:]
_N1, _N2, _N3 = PADE36_NUM[1:]
_D1, _D2, _D3, _D4, _D5, _D6 = PADE36_DEN[1:]


@njit(cache=True)
def pade14_scalar(v, beta):
    """Padé [1/4] COR, Eq. (9), for one speed ``v`` (m/s, sign ignored); njit.

    Kernels trust their input: ``beta >= 0`` finite, ``v`` not NaN.
    """
    s = math.sqrt(beta) * abs(v) ** 0.1
    c1, b1, b2, b3, b4 = _C1, _B1, _B2, _B3, _B4
    if s <= 1.0:
        return (1.0 + c1 * s) / (1.0 + s * (b1 + s * (b2 + s * (b3 + s * b4))))
    x = 1.0 / s  # divide numerator and denominator by s^4
    x2 = x * x
    return (x2 * x * (x + c1)) / (x2 * x * (x + b1) + b2 * x2 + b3 * x + b4)


@njit(cache=True)
def pade36_scalar(v, beta):
    """Padé [3/6] COR of Müller & Pöschel (2011) for one speed ``v`` (m/s); njit."""
    s = math.sqrt(beta) * abs(v) ** 0.1
    n1, n2, n3 = _N1, _N2, _N3
    d1, d2, d3, d4, d5, d6 = _D1, _D2, _D3, _D4, _D5, _D6
    if s <= 1.0:
        num = 1.0 + s * (n1 + s * (n2 + s * n3))
        den = 1.0 + s * (d1 + s * (d2 + s * (d3 + s * (d4 + s * (d5 + s * d6)))))
        return num / den
    x = 1.0 / s  # divide by s^6
    num = x**3 * (((x + n1) * x + n2) * x + n3)
    den = ((((((x + d1) * x + d2) * x + d3) * x + d4) * x + d5) * x) + d6
    return num / den


def _horner(coeffs, x):
    """sum_k coeffs[k] x^k (numpy, vectorised)."""
    out = np.full_like(x, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * x + c
    return out


def _pade_vectorised(v, beta, num, den):
    """Evaluate a Padé approximant num(v*)/den(v*), safely for v* -> inf."""
    s = np.sqrt(beta) * np.abs(v) ** 0.1
    small = s <= 1.0
    out = np.empty_like(s)
    ss = s[small]
    out[small] = _horner(num, ss) / _horner(den, ss)
    big = ~small
    if np.any(big):
        x = 1.0 / s[big]  # multiply numerator and denominator by x^(len(den)-1)
        shift = len(den) - len(num)
        out[big] = x**shift * _horner(num[::-1], x) / _horner(den[::-1], x)
    return out


def _valid_speed_and_beta(v_mps, beta):
    try:
        v = np.asarray(v_mps, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(
            f"v_mps: must be a number or an array of numbers, got {v_mps!r}"
        ) from None
    if np.isnan(v).any():
        raise ParameterError("v_mps: contains NaN; give finite impact speeds in m/s")
    try:
        beta = float(beta)
    except (TypeError, ValueError):
        raise ParameterError(f"beta: must be a number, got {beta!r}") from None
    if not (math.isfinite(beta) and beta >= 0.0):
        raise ParameterError(f"beta: must be finite and >= 0 (s^(1/5) m^(-1/5)), got {beta!r}")
    return v, beta


def _finish(out, v):
    return float(out[()]) if v.ndim == 0 else out


def eps_pade14(v_mps, *, beta=BETA_DEFAULT):
    """Microscopic normal COR from the Padé [1/4] approximant, seed paper Eq. (9).

    Parameters
    ----------
    v_mps : float or array_like
        Normal impact speed at the contact point in m/s (any shape). The sign is
        ignored (``eps(v) = eps(|v|)``); ``inf`` gives 0.
    beta : float, optional
        Viscoelastic material constant in s^(1/5) m^(-1/5), ``>= 0``
        (default 0.0467, the seed paper's fit). ``beta = 0`` is the elastic limit.

    Returns
    -------
    eps : float or ndarray
        COR in (0, 1], same shape as ``v_mps``; exactly 1 at ``v = 0``.

    Raises
    ------
    ParameterError
        NaN speeds, a negative / non-finite ``beta`` or non-numeric input.

    References
    ----------
    Seed paper Eq. (9); P. Müller and T. Pöschel, Phys. Rev. E 84, 021302 (2011).
    """
    v, beta = _valid_speed_and_beta(v_mps, beta)
    out = _pade_vectorised(np.atleast_1d(v), beta, PADE14_NUM, PADE14_DEN)
    return _finish(out.reshape(v.shape), v)


def eps_pade36(v_mps, *, beta=BETA_DEFAULT):
    """Microscopic normal COR from the Padé [3/6] approximant (Müller & Pöschel 2011).

    Same arguments, units and behaviour as :func:`eps_pade14`; closer to the exact
    series than [1/4] for ``v* = beta^(1/2) v^(1/10)`` of order one.

    References
    ----------
    P. Müller and T. Pöschel, Phys. Rev. E 84, 021302 (2011); seed paper Eq. (9).
    """
    v, beta = _valid_speed_and_beta(v_mps, beta)
    out = _pade_vectorised(np.atleast_1d(v), beta, PADE36_NUM, PADE36_DEN)
    return _finish(out.reshape(v.shape), v)


def _positive(name, value, *, allow_inf=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {value!r}") from None
    if math.isnan(x) or x <= 0.0 or (math.isinf(x) and not allow_inf):
        kind = "> 0 (inf allowed)" if allow_inf else "finite and > 0"
        raise ParameterError(f"{name}: must be {kind}, got {value!r}")
    return x


def _poisson(name, value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {value!r}") from None
    if not (-1.0 < x <= 0.5):
        raise ParameterError(f"{name}: Poisson ratio must be in (-1, 0.5], got {value!r}")
    return x


def beta_from_material(
    *,
    radius_m,
    mass_kg,
    youngs_modulus_Pa,
    poisson_ratio,
    dissipative_A_s,
    plate_youngs_modulus_Pa=math.inf,
    plate_poisson_ratio=0.0,
    plate_radius_m=math.inf,
    plate_mass_kg=math.inf,
):
    """Viscoelastic constant beta of Eq. (9) from material data.

    ``beta = (3/2) A (rho / m_eff)^(2/5)`` with the Hertz constant
    ``rho = (4/3) E_eff sqrt(R_eff)``, ``1/E_eff = (1 - nu1^2)/E1 + (1 - nu2^2)/E2``,
    ``1/R_eff = 1/R1 + 1/R2``, ``1/m_eff = 1/m1 + 1/m2``.  Body 2 is the plate:
    its defaults (``E2 = R2 = m2 = inf``) make it rigid, flat and immovable, so that
    ``E_eff = E1/(1 - nu1^2)``, ``R_eff = R1``, ``m_eff = m1``.

    Units: ``rho`` in kg m^(-1/2) s^(-2) (Pa m^(1/2)); ``rho/m_eff`` in m^(-1/2) s^(-2);
    its 2/5 power in m^(-1/5) s^(-4/5); times ``A`` (s) gives ``beta`` in s^(1/5) m^(-1/5).

    Parameters
    ----------
    radius_m, mass_kg : float
        Ball radius (m) and mass (kg), > 0.
    youngs_modulus_Pa, poisson_ratio : float
        Ball Young's modulus (Pa, > 0) and Poisson ratio (in (-1, 0.5]).
    dissipative_A_s : float
        Dissipative constant ``A`` (s, >= 0) of the viscoelastic force
        ``F = rho xi^(3/2) + (3/2) A rho sqrt(xi) dxi/dt``.
    plate_youngs_modulus_Pa, plate_poisson_ratio, plate_radius_m, plate_mass_kg : float
        The second body; ``inf`` (the defaults) means rigid / flat / immovable.

    Returns
    -------
    beta : float
        In s^(1/5) m^(-1/5).

    References
    ----------
    P. Müller and T. Pöschel, Phys. Rev. E 84, 021302 (2011); seed paper Eq. (9).
    """
    R1 = _positive("radius_m", radius_m)
    m1 = _positive("mass_kg", mass_kg)
    E1 = _positive("youngs_modulus_Pa", youngs_modulus_Pa)
    nu1 = _poisson("poisson_ratio", poisson_ratio)
    E2 = _positive("plate_youngs_modulus_Pa", plate_youngs_modulus_Pa, allow_inf=True)
    nu2 = _poisson("plate_poisson_ratio", plate_poisson_ratio)
    R2 = _positive("plate_radius_m", plate_radius_m, allow_inf=True)
    m2 = _positive("plate_mass_kg", plate_mass_kg, allow_inf=True)
    try:
        A = float(dissipative_A_s)
    except (TypeError, ValueError):
        raise ParameterError(
            f"dissipative_A_s: must be a number, got {dissipative_A_s!r}"
        ) from None
    if not (math.isfinite(A) and A >= 0.0):
        raise ParameterError(
            f"dissipative_A_s: must be finite and >= 0 (s), got {dissipative_A_s!r}"
        )
    inv_E = (1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2  # 1/inf = 0: rigid plate
    E_eff = 1.0 / inv_E
    R_eff = 1.0 / (1.0 / R1 + 1.0 / R2)
    m_eff = 1.0 / (1.0 / m1 + 1.0 / m2)
    rho = 4.0 / 3.0 * E_eff * math.sqrt(R_eff)
    return 1.5 * A * (rho / m_eff) ** 0.4
