"""Air drag on a sphere and the vertical flight of a bouncing ball with drag.

The drag acceleration of a sphere of mass ``m`` and radius ``R`` moving with
velocity ``v`` through still air is modelled as the sum of a linear (Stokes) and a
quadratic (form-drag) term,

.. math::

    \\mathbf a = \\mathbf g - k_1 \\mathbf v - k_2 |\\mathbf v| \\mathbf v, \\qquad
    k_1 = \\frac{6\\pi\\mu R}{m}, \\qquad
    k_2 = \\frac{\\rho_\\text{air} C_d \\pi R^2}{2 m},

with ``k1`` in 1/s and ``k2`` in 1/m. The sum is the usual engineering
interpolation between the Stokes (Re << 1) and Newton (Re >> 1) regimes; for a
ping-pong ball at 1 m/s (Re ~ 2600) the quadratic term is ~ 50 times the linear one.

Vertical flight (derivation; seed paper Sec. 2.1 "air drag", Eq. (2))
---------------------------------------------------------------------
z points up. During the ascent (``v > 0``) ``dv/dt = -(g + k1 v + k2 v^2) =: -Q_up(v)``;
during the descent, with the downward speed ``u = -v > 0``,
``du/dt = g - k1 u - k2 u^2 =: Q_dn(u)``. Using the speed as the independent variable
(``dz = v dv / (dv/dt)``) the times and heights are integrals of rational functions
with closed forms:

* Ascent from launch speed ``v0`` to the apex::

      t_up(v0) = int_0^v0 dv / Q_up(v) = v0 / (g + k1 v0 / 2) * G(X),
      X = m v0^2 / (g + k1 v0 / 2)^2,  m = k2 g - k1^2 / 4,

  with ``G(X) = atan(sqrt X)/sqrt X`` (X > 0), ``atanh(sqrt(-X))/sqrt(-X)`` (X < 0), 1 at 0
  (the constant-coefficient Riccati solution, the difference of two arctangents
  combined into one). The apex height is::

      H(v0) = int_0^v0 v dv / Q_up(v) = [log1p((k1 v0 + k2 v0^2)/g) - k1 t_up] / (2 k2)

  when ``k1^2 < 4 k2 g`` (always so in air for a ball heavier than ~10 µg), and when
  the roots ``-p > -s`` of ``Q_up`` are real,
  ``H = [s psi(v0/s) - p psi(v0/p)] / sqrt(k1^2 - 4 k2 g)``
  with ``psi(x) = log1p(x) - x``; for ``k2 = 0`` this is ``H = -(g/k1^2) psi(k1 v0/g)``.

* Descent from rest at height ``H`` to the plate. ``Q_dn(u) = k2 (uT - u)(u + q)``
  with the terminal speed ``uT = 2g/(b + k1)``, ``q = (b + k1)/(2 k2)``,
  ``b = sqrt(k1^2 + 4 k2 g)``. Partial fractions, with the linear parts cancelling
  exactly, give the cancellation-free forms::

      t_dn(u) = [log1p(u/q) - log1p(-u/uT)] / b,
      h_dn(u) = -[uT psi(-u/uT) + q psi(u/q)] / b,

  both sums of positive terms. (For ``k2 = 0``: ``q = inf`` and the q-terms vanish;
  for no drag ``t = u/g``, ``h = u^2/(2g)``.) The impact speed after a fall from
  ``H`` is the root of ``h_dn(u) = H`` on ``[0, min(uT, sqrt(2 g H))]``, found by a
  bracketed Newton iteration to a relative step of 1e-15. Eliminating
  ``log(1 - u/uT)`` between ``t_dn`` and ``h_dn`` gives the descent time in the form
  used for flights, ``t_dn = (H + log1p(u/q)/k2) / uT`` (well conditioned also near
  the terminal speed; for ``k2 = 0`` it is the momentum balance ``t = (u + k1 H)/g``).

Accuracy: the closed forms are exact; floating point evaluation gives relative
errors of a few 1e-16 except in ``H`` for ``k2 > 0`` at launch speeds below
``k1/k2`` (0.02 m/s for a ping-pong ball, 0.12 m/s for a 3-mm steel ball) where the
log and the linear term partly cancel (error ~ 1e-16 · k1/(k2 v0)). The test suite
checks flight times and impact speeds against ``scipy.integrate.solve_ivp``
(DOP853, rtol 1e-13) to 1e-10 and against adaptive quadrature of the integrals to
1e-12 over ping-pong, steel, Stokes-only and quadratic-only parameters.

References
----------
Seed paper, Sec. 2.1 (air drag as a measurement error) and Eq. (2) (COR from flight times).
L. D. Landau & E. M. Lifshitz, Fluid Mechanics, Sec. 20 (Stokes drag); Sec. 45 (form drag).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.constants import G_MPS2
from model.errors import ParameterError

__all__ = [
    "drag_constants",
    "drag_acceleration",
    "ascent",
    "fall_time_from_speed",
    "fall_height_from_speed",
    "impact_speed_from_height",
    "vertical_flight_time",
    "impact_speed_after_flight",
    "launch_speed_from_flight_time",
    "drag_corrected_cor",
    "flight_speed_maps",
]


# ---------------------------------------------------------------------------- constants
# mean density of a ball that falls through air: above air (1.2 kg/m^3; a beach ball has
# ~1.5) and below the densest element (osmium, 22.6e3 kg/m^3)
BALL_DENSITY_RANGE_KGPM3 = (1.2, 2.3e4)


def check_ball_density(*, mass_kg: float, radius_m: float) -> float:
    """Mean density ``m / (4/3 pi R^3)`` of a ball, refused outside
    :data:`BALL_DENSITY_RANGE_KGPM3` (the usual cause is a unit mistake: mm for m, g for kg).

    Examples
    --------
    >>> round(check_ball_density(mass_kg=0.0027, radius_m=0.02))
    81
    """
    density = mass_kg / (4.0 / 3.0 * math.pi * radius_m**3) if radius_m < 1e100 else 0.0
    lo, hi = BALL_DENSITY_RANGE_KGPM3
    if not (lo <= density <= hi):
        hint = "radius in mm instead of m, or mass in g instead of kg?"
        raise ParameterError(
            f"mass_kg = {mass_kg:g} and radius_m = {radius_m:g} give a mean density of "
            f"{density:.3g} kg/m^3, outside [{lo:g}, {hi:g}] (lighter than air, or denser "
            f"than osmium): looks like a unit mistake ({hint})"
        )
    return density


def drag_constants(
    *,
    mass_kg: float,
    radius_m: float,
    air_density_kgpm3: float = 1.2,  # dry air at 20 °C, sea level
    viscosity_Pas: float = 1.81e-5,  # dynamic viscosity of air at 20 °C
    drag_coefficient: float = 0.47,  # smooth sphere, 1e3 < Re < 2e5
) -> tuple[float, float]:
    """Linear and quadratic drag constants of a sphere.

    Parameters
    ----------
    mass_kg : float
        Ball mass in kg (> 0).
    radius_m : float
        Ball radius in m (> 0).
    air_density_kgpm3 : float
        Air density in kg/m^3 (>= 0; 0 switches the quadratic term off).
    viscosity_Pas : float
        Dynamic viscosity of air in Pa·s (>= 0; 0 switches the Stokes term off).
    drag_coefficient : float
        Quadratic drag coefficient C_d (>= 0).

    Returns
    -------
    k1_per_s, k2_per_m : float
        ``k1 = 6 pi mu R / m`` (1/s) and ``k2 = rho C_d pi R^2 / (2 m)`` (1/m), such
        that the acceleration is ``a = g_vec - k1 v - k2 |v| v``.

    References
    ----------
    Seed paper Sec. 2.1 (air drag); Stokes drag 6πμRv; form drag ½ρC_d A v².
    """
    mass_kg = _finite("mass_kg", mass_kg, positive=True)
    radius_m = _finite("radius_m", radius_m, positive=True)
    rho = _finite("air_density_kgpm3", air_density_kgpm3)
    mu = _finite("viscosity_Pas", viscosity_Pas)
    cd = _finite("drag_coefficient", drag_coefficient)
    k1 = 6.0 * math.pi * mu * radius_m / mass_kg
    k2 = 0.5 * rho * cd * math.pi * radius_m**2 / mass_kg
    return k1, k2


@njit(cache=True)
def drag_acceleration(vx, vy, vz, k1, k2, g):
    """Acceleration (ax, ay, az) of a sphere with velocity (vx, vy, vz), z up.

    ``a = (0, 0, -g) - k1 v - k2 |v| v``. Plain scalar njit function for 3-D
    flight integrators (e.g. RK4 of the bouncing engine); call it from njit code or
    Python. Units: m/s in, m/s^2 out; ``k1`` 1/s, ``k2`` 1/m, ``g`` m/s^2 (> 0).

    References
    ----------
    Seed paper Sec. 2.1 (air drag).
    """
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = k1 + k2 * speed
    return -c * vx, -c * vy, -g - c * vz


# ---------------------------------------------------------------------------- helpers
def _finite(name, value, *, positive=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0 or (positive and x == 0):
        need = "> 0" if positive else ">= 0"
        raise ParameterError(f"{name}: must be finite and {need}, got {value!r}")
    return x


def _params(k1, k2, g):
    k1 = _finite("k1", k1)
    k2 = _finite("k2", k2)
    g = _finite("g", g, positive=True)
    return k1, k2, g


def _speeds(name, v, *, allow_zero=True):
    arr = np.asarray(v, dtype=float)
    if arr.size and (
        not np.all(np.isfinite(arr)) or np.any(arr < 0) or (not allow_zero and np.any(arr == 0))
    ):
        need = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name}: all values must be finite and {need}")
    return arr


def _psi(x):
    """``log1p(x) - x`` for x > -1, accurate also for small |x| (series for |x| < 0.25)."""
    x = np.asarray(x, dtype=float)
    out = np.empty_like(x)
    small = np.abs(x) < 0.25
    big = ~small
    out[big] = np.log1p(x[big]) - x[big]
    xs = x[small]
    # log1p(x) - x = sum_{n>=2} (-1)^(n+1) x^n / n ; 0.25^40/40 < 1e-25: 40 terms suffice
    acc = np.zeros_like(xs)
    for n in range(40, 1, -1):
        acc = ((-1.0) ** (n + 1)) / n + xs * acc
    out[small] = acc * xs * xs
    return out


def _g_of_x(X):
    """``atan(sqrt X)/sqrt X`` (X>0), ``atanh(sqrt -X)/sqrt -X`` (X<0), series near 0."""
    X = np.asarray(X, dtype=float)
    out = np.empty_like(X)
    small = np.abs(X) < 1e-2
    pos = (X > 0) & ~small
    neg = (X < 0) & ~small
    r = np.sqrt(X[pos])
    out[pos] = np.arctan(r) / r
    r = np.sqrt(-X[neg])
    out[neg] = np.arctanh(r) / r
    xs = X[small]
    # sum (-X)^n/(2n+1); |X|<1e-2: 10 terms give < 1e-21
    acc = np.zeros_like(xs)
    for n in range(10, -1, -1):
        acc = 1.0 / (2 * n + 1) - xs * acc
    out[small] = acc
    return out


def _descent_roots(k1, k2, g):
    """``(b, uT, q)`` of ``Q_dn(u) = k2 (uT - u)(u + q)``; inf where the root does not exist."""
    b = math.sqrt(k1 * k1 + 4.0 * k2 * g)
    uT = 2.0 * g / (b + k1) if b + k1 > 0 else math.inf
    q = (b + k1) / (2.0 * k2) if k2 > 0 else math.inf
    return b, uT, q


# ---------------------------------------------------------------------------- ascent / descent
def ascent(v0_mps, *, k1, k2, g=G_MPS2):
    """Time to the apex and apex height of a ball launched upward at ``v0``.

    Parameters
    ----------
    v0_mps : array_like
        Launch speed(s) in m/s (>= 0).
    k1, k2 : float
        Drag constants (1/s, 1/m) of :func:`drag_constants`.
    g : float
        Gravitational acceleration in m/s^2 (> 0).

    Returns
    -------
    t_up_s, H_m : ndarray
        Ascent time in s and apex height in m (shape of ``v0_mps``).

    References
    ----------
    Seed paper Sec. 2.1; closed forms derived in the module docstring.
    """
    k1, k2, g = _params(k1, k2, g)
    v0 = _speeds("v0_mps", v0_mps)
    return _ascent(v0, k1, k2, g)


def _ascent(v0, k1, k2, g):
    den = g + 0.5 * k1 * v0
    m = k2 * g - 0.25 * k1 * k1
    t_up = v0 / den * _g_of_x(m * v0 * v0 / (den * den))
    if k2 == 0.0:
        H = v0 * v0 / (2.0 * g) if k1 == 0.0 else -(g / k1**2) * _psi(k1 * v0 / g)
    elif m > 0.0:
        H = (np.log1p((k1 * v0 + k2 * v0 * v0) / g) - k1 * t_up) / (2.0 * k2)
    else:  # real roots -p > -s of k2 v^2 + k1 v + g (a very light particle or viscous fluid)
        d = math.sqrt(-4.0 * m)
        s = (k1 + d) / (2.0 * k2)
        p = 2.0 * g / (k1 + d)
        if d > 1e-3 * k1:
            H = (s * _psi(v0 / s) - p * _psi(v0 / p)) / d
        else:  # nearly double root: the log form has no cancellation there
            H = (np.log1p((k1 * v0 + k2 * v0 * v0) / g) - k1 * t_up) / (2.0 * k2)
    return t_up, np.asarray(H, dtype=float)


def fall_time_from_speed(u_mps, *, k1, k2, g=G_MPS2):
    """Time for a ball falling from rest to reach the downward speed ``u`` (< terminal speed).

    References
    ----------
    Module docstring: ``t_dn(u) = [log1p(u/q) - log1p(-u/uT)]/b``.
    """
    k1, k2, g = _params(k1, k2, g)
    u = _speeds("u_mps", u_mps)
    _check_below_terminal(u, k1, k2, g)
    return _fall_time(u, k1, k2, g)


def fall_height_from_speed(u_mps, *, k1, k2, g=G_MPS2):
    """Height fallen from rest until the downward speed is ``u`` (< terminal speed).

    References
    ----------
    Module docstring: ``h_dn(u) = -[uT psi(-u/uT) + q psi(u/q)]/b``.
    """
    k1, k2, g = _params(k1, k2, g)
    u = _speeds("u_mps", u_mps)
    _check_below_terminal(u, k1, k2, g)
    return _fall_height(u, k1, k2, g)


def _check_below_terminal(u, k1, k2, g):
    _, uT, _ = _descent_roots(k1, k2, g)
    if u.size and np.any(u >= uT):
        raise ParameterError(f"u_mps: a falling ball never reaches the terminal speed {uT:.6g} m/s")


def _fall_time(u, k1, k2, g):
    b, uT, q = _descent_roots(k1, k2, g)
    if b == 0.0:
        return u / g
    t = -np.log1p(-u / uT)
    if math.isfinite(q):
        t = t + np.log1p(u / q)
    return t / b


def _fall_height(u, k1, k2, g):
    b, uT, q = _descent_roots(k1, k2, g)
    if b == 0.0:
        return u * u / (2.0 * g)
    h = -uT * _psi(-u / uT)
    if math.isfinite(q):
        h = h - q * _psi(u / q)
    return h / b


def _bracketed_newton(fun, lo, hi, x0, *, rtol=1e-15, maxiter=200):
    """Vectorised safeguarded Newton for increasing ``fun`` (returns f - target, f').

    Elements are frozen once converged (relative step <= ``rtol``, or f = 0, or the
    bracket closed); a Newton step leaving the bracket ``[lo, hi]`` is replaced by
    bisection. ``fun`` is called on the still-active elements only, with their indices.
    """
    x = x0.astype(float, copy=True)
    lo = lo.astype(float, copy=True)
    hi = hi.astype(float, copy=True)
    active = np.arange(x.size)
    for _ in range(maxiter):
        if active.size == 0:
            break
        xa = x[active]
        f, df = fun(xa, active)
        la = np.where(f < 0, xa, lo[active])
        ha = np.where(f > 0, xa, hi[active])
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(df > 0, f / df, np.inf)
        xn = xa - step
        small = np.abs(step) <= rtol * np.abs(xa)
        bad = ~small & (~np.isfinite(xn) | (xn <= la) | (xn >= ha))
        xn = np.where(bad, 0.5 * (la + ha), xn)
        done = small | (f == 0) | (ha - la <= rtol * np.abs(ha))
        x[active], lo[active], hi[active] = np.where(f == 0, xa, xn), la, ha
        active = active[~done]
    return x


def impact_speed_from_height(H_m, *, k1, k2, g=G_MPS2):
    """Speed at which a ball dropped from rest at height ``H`` hits the plate.

    Root of ``h_dn(u) = H`` (bracketed Newton, relative step 1e-15).

    References
    ----------
    Module docstring (descent closed forms).
    """
    k1, k2, g = _params(k1, k2, g)
    H = _speeds("H_m", H_m)
    return _impact_speed_from_height(H, k1, k2, g).reshape(H.shape)


def _impact_speed_from_height(H, k1, k2, g):
    H = np.atleast_1d(np.asarray(H, dtype=float))
    out = np.zeros_like(H)
    pos = H > 0
    if not np.any(pos):
        return out
    b, uT, q = _descent_roots(k1, k2, g)
    Hp = H[pos]
    u_free = np.sqrt(2.0 * g * Hp)
    if b == 0.0:
        out[pos] = u_free
        return out
    hi = np.minimum(u_free, uT)
    lo = np.zeros_like(hi)
    # Newton on sqrt(h(u)) - sqrt(H): linear near u = 0, so well conditioned there
    sH = np.sqrt(Hp)

    def fun(u, idx):
        h = _fall_height(u, k1, k2, g)
        sh = np.sqrt(h)
        dh = u / (k2 * (uT - u) * (u + q)) if math.isfinite(q) else u / (g - k1 * u)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(sh > 0, dh / (2.0 * sh), 1.0 / math.sqrt(2.0 * g))
        return sh - sH[idx], d

    x0 = np.minimum(u_free, 0.999 * hi) if math.isfinite(uT) else u_free
    x0 = np.where(x0 >= uT, 0.5 * (lo + hi), x0)
    out[pos] = _bracketed_newton(fun, lo, hi, x0)
    return out


# ---------------------------------------------------------------------------- flights
def vertical_flight_time(v0_mps, *, k1, k2, g=G_MPS2):
    """Time from launch (upward at ``v0``, from the plate) until the ball is back on the plate.

    Parameters
    ----------
    v0_mps : array_like
        Launch speed(s) in m/s (>= 0).
    k1, k2 : float
        Drag constants (1/s, 1/m), see :func:`drag_constants`.
    g : float
        Gravitational acceleration in m/s^2.

    Returns
    -------
    ndarray
        Flight time(s) in s; ``2 v0 / g`` without drag.

    References
    ----------
    Seed paper Eq. (2) (the drag-free inverse) and Sec. 2.1 (air drag).
    """
    k1, k2, g = _params(k1, k2, g)
    v0 = _speeds("v0_mps", v0_mps)
    t, _ = _flight(np.atleast_1d(v0), k1, k2, g)
    return t.reshape(v0.shape)


def impact_speed_after_flight(v0_mps, *, k1, k2, g=G_MPS2):
    """Impact speed at the plate of a ball launched upward from the plate at ``v0``.

    References
    ----------
    Seed paper Sec. 2.1 (air drag); equal to ``v0`` without drag.
    """
    k1, k2, g = _params(k1, k2, g)
    v0 = _speeds("v0_mps", v0_mps)
    _, u = _flight(np.atleast_1d(v0), k1, k2, g)
    return u.reshape(v0.shape)


def _flight(v0, k1, k2, g):
    t_up, H = _ascent(v0, k1, k2, g)
    u = _impact_speed_from_height(H, k1, k2, g)
    return t_up + _fall_time_from_height(H, u, k1, k2, g), u


def _fall_time_from_height(H, u, k1, k2, g):
    """Descent time from height H (impact speed u), ``(H + log1p(u/q)/k2) / uT``.

    Same value as :func:`_fall_time` (eliminate ``log(1 - u/uT)`` between ``t_dn`` and
    ``h_dn``), but well conditioned also when u is close to the terminal speed.
    """
    b, uT, q = _descent_roots(k1, k2, g)
    if b == 0.0:
        return u / g
    x = u / q if math.isfinite(q) else np.zeros_like(u)
    with np.errstate(divide="ignore", invalid="ignore"):
        lx = np.where(x > 1e-300, np.log1p(x) / np.where(x > 0, x, 1.0), 1.0)
    return (H + 2.0 * u / (b + k1) * lx) / uT


def launch_speed_from_flight_time(dtau_s, *, k1, k2, g=G_MPS2):
    """Launch speed of a vertical flight lasting ``dtau`` (inverse of :func:`vertical_flight_time`).

    The flight time is strictly increasing in the launch speed, with
    ``dT/dv0 = (1 + v0/u) / (g + k1 v0 + k2 v0^2)`` (u: impact speed); the root is
    found by a vectorised bracketed Newton iteration started at the drag-free value
    ``g dtau / 2`` (a lower bound: drag shortens a flight of given launch speed).

    Parameters
    ----------
    dtau_s : array_like
        Flight time(s) in s (>= 0).

    Returns
    -------
    ndarray
        Launch speed(s) in m/s; ``g dtau / 2`` without drag (Eq. (2)).

    References
    ----------
    Seed paper Eq. (2) and Sec. 2.1.
    """
    k1, k2, g = _params(k1, k2, g)
    dtau = _speeds("dtau_s", dtau_s)
    shape = dtau.shape
    d = np.atleast_1d(dtau)
    out = 0.5 * g * d
    if k1 == 0.0 and k2 == 0.0:
        return out.reshape(shape)
    pos = d > 0
    if np.any(pos):
        dp = d[pos]
        lo = 0.5 * g * dp
        hi = 2.0 * lo
        for _ in range(200):  # bracket: double hi until T(hi) > dtau
            t_hi, _ = _flight(hi, k1, k2, g)
            short = t_hi <= dp
            if not np.any(short):
                break
            hi = np.where(short, 2.0 * hi, hi)

        def fun(v, idx):
            t, u = _flight(v, k1, k2, g)
            with np.errstate(divide="ignore", invalid="ignore"):
                dT = np.where(u > 0, (1.0 + v / u), 2.0) / (g + k1 * v + k2 * v * v)
            return t - dp[idx], dT

        x0 = lo * (1.0 + 1e-12)
        out[pos] = _bracketed_newton(fun, lo * (1.0 - 1e-12), hi, x0)
    return out.reshape(shape)


def drag_corrected_cor(dtau_s, *, k1, k2, g=G_MPS2):
    """Impact speeds and COR of a bounce sequence from its flight times, with air drag.

    Flight ``j`` (duration ``dtau[j]``) joins impacts ``j`` and ``j+1``. For the
    impact between flights ``j-1`` and ``j``, the launch speed after it is
    ``V'_j = launch_speed_from_flight_time(dtau[j])`` and its impact speed is the
    arrival speed of flight ``j-1``, ``V_j = impact_speed_after_flight(V'_{j-1})``;
    ``eps_j = V'_j / V_j``. Without drag this is exactly Eq. (2):
    ``V_j = g dtau[j-1] / 2`` and ``eps_j = dtau[j] / dtau[j-1]``.

    Parameters
    ----------
    dtau_s : array_like, shape (n,)
        Consecutive flight times of one sequence, in s (> 0).

    Returns
    -------
    V_mps, eps : ndarray, shape (n-1,)
        Impact speed (m/s) and COR of the impacts that end flights 0..n-2.

    References
    ----------
    Seed paper Eq. (1), Eq. (2) and Sec. 2.1 (air drag).
    """
    k1, k2, g = _params(k1, k2, g)
    dtau = _speeds("dtau_s", dtau_s, allow_zero=False)
    if dtau.ndim != 1:
        raise ParameterError("dtau_s: must be one-dimensional (one bounce sequence)")
    if dtau.size < 2:
        return np.empty(0), np.empty(0)
    launch = launch_speed_from_flight_time(dtau, k1=k1, k2=k2, g=g)
    _, arrive = _flight(launch[:-1], k1, k2, g)
    return arrive, launch[1:] / arrive


def flight_speed_maps(*, k1, k2, g=G_MPS2):
    """The two maps of a drag-corrected Eq. (2): ``(speed_from_dtau, launch_speed_from_dtau)``.

    ``launch_speed_from_dtau(dtau)`` is the launch speed of a vertical flight lasting
    ``dtau`` (:func:`launch_speed_from_flight_time`), ``speed_from_dtau(dtau)`` the speed at
    which that flight arrives at the plate (:func:`impact_speed_after_flight` of it). With
    them, impact ``i`` (ending flight ``dtau_i``) has ``V_i = speed_from_dtau(dtau_i)`` and
    ``eps_i = launch_speed_from_dtau(dtau_{i+1}) / V_i`` -- the hook of
    ``acoustics.sequence.impact_table``; both are ``g dtau / 2`` without drag.

    References
    ----------
    Seed paper Eq. (2) and Sec. 2.1 (air drag).
    """
    k1, k2, g = _params(k1, k2, g)

    def launch_speed_from_dtau(dtau_s):
        return launch_speed_from_flight_time(dtau_s, k1=k1, k2=k2, g=g)

    def speed_from_dtau(dtau_s):
        v0 = launch_speed_from_flight_time(dtau_s, k1=k1, k2=k2, g=g)
        _, u = _flight(np.atleast_1d(v0), k1, k2, g)
        return u.reshape(np.shape(v0))

    return speed_from_dtau, launch_speed_from_dtau
