"""Analytic distribution of the COR of a rough sphere (seed paper Sec. 3.2–3.3).

Derivation (re-derived here; the extracted Eqs. (29)–(34) are garbled)
----------------------------------------------------------------------
Closed-form impact of a sphere (model/impact.py, Eqs. (21)–(26)), with impact speed
``v = -V_z > 0``, ``I = J/M = 2R^2/5``, ``a = 1 + eps_n`` and the paper's approximations:
(i) axes turned so that ``Omega_x = -Omega_y`` and ``r_x + r_y ~ r_xy`` (Eq. (27)), so the
normal contact velocity is ``-v + Omega_x r_xy``; (ii) ``r_z`` constant, ``|r_z| = R + rho``,
so ``r^2 + I = x^2 + c`` with ``x = r_xy``, ``c = I + r_z^2``; (iii) ``eps_n`` evaluated at ``v``.
Eq. (23) becomes

    eps = g(x) = -1 + a c (v - w x) / (v (x^2 + c)),       w = Omega_x .

Inverting ``g(x) = t`` gives the quadratic ``(1+t) v x^2 + Q w x + c v (t - eps_n) = 0``,
``Q = a c`` (Eq. (32)), with discriminant

    D(t) = Q^2 w^2 + 4 c v^2 (1 + t)(eps_n - t)                         (cf. Eq. (30))

and roots ``x_(+/-) = (-Q w +/- sqrt(D)) / (2 (1+t) v)``. Implicit differentiation gives
``|dx/dt| = v (x^2 + c) / sqrt(D)``. With the Rayleigh density of Eq. (15),
``p(x) = 2 pi lambda x exp(-pi lambda x^2)``, Eq. (28) is

    p_eps(t) = sum over roots x >= 0 of  2 pi lambda x exp(-pi lambda x^2) v (x^2 + c) / sqrt(D),

and the CDF follows in closed form: for ``t < eps_n`` one root ``x_+`` is positive and
``P(eps <= t) = exp(-pi lambda x_+^2)``; for ``t >= eps_n`` both roots are positive only if
``w < 0`` (g rises above ``eps_n`` before falling), and
``P(eps <= t) = 1 - exp(-pi lambda x_-^2) + exp(-pi lambda x_+^2)``; where ``D < 0`` (above
the maximum of g) the density is 0 and the CDF 1. For ``w = 0`` the support is
``(-1, eps_n]`` with a finite jump at ``eps_n`` (density ``pi lambda c / a`` there); for
``w < 0`` the density has an integrable ``(t_max - t)^(-1/2)`` edge at the maximum of g.

Spread of the angular velocity (Eqs. (33)–(34), re-derived): the closed form gives
``Omega'_x = Omega_x + P_z r_y / (M (I + r_z^2))`` with ``P_z = M v (1 + eps)``. With
``r_y`` normal, variance ``1/(2 pi lambda)`` (Eq. (19)), the increment is normal with

    sigma = v (1 + eps) / ((I + r_z^2) sqrt(2 pi lambda)).

The extracted Eq. (30) has ``(1 + eps_n) Q Omega_x^2`` where we find ``Q^2 Omega_x^2``; only the
latter has the units of the other term (m^4 s^-2), so we take the extraction to be garbled.
(The extracted Eq. (34) reads ``(1 + r_z^2/(r_z^2 + I))/I`` instead of ``1/(I + r_z^2)``;
its own Eq. (33) simplifies to ours.)

Contact law (``contact``; model/impact.py)
------------------------------------------
Everything above is the seed's law, ``contact="paper"`` (Eqs. (6)–(8), ``eps_t = 1``: the
closed form (21)–(26) keeps the tangential contact velocity). The contact normal is the
plate normal ``e_z``; what is tilted is the contact vector ``r`` (angle ~ ``r_xy/R`` from
``-e_z``). Under the other laws (re-derived here):

* ``"frictionless"``: ``P = J e_z`` with ``J = -(1 + eps_n) v_n / (1/M + |r x e_z|^2/(M I))``
  and ``|r x e_z|^2 = r_xy^2``, so ``eps = -1 + a I (v - w x) / (v (x^2 + I))``: the
  same closed form with ``c = I`` instead of ``c = I + r_z^2`` (``r_z`` drops out), and
  ``Omega'_x = Omega_x + r_y P_z / (M I)``: Eq. (34) with ``I`` for ``I + r_z^2``. Every
  function of this module takes ``contact="frictionless"``. Since ``I = 2R^2/5`` against
  ``I + r_z^2 ~ 7R^2/5``, the spread of eps is ~3.5x wider (``1 - eps`` grows as ``x^2/c``).
* ``"rough"`` (``v'_t = -eps_t v_t``): ``P = K^-1 dv`` with ``dv = -(1 + eps_n) v_n e_z
  - (1 + eps_t) v_t`` gives ``P_z/M = [-(1 + eps_n) v_n (I + r_z^2) - (1 + eps_t) r_z
  (r_xy . v_t)] / (I + r^2)``: eps then depends on the tangential contact velocity and
  on its angle to ``r_xy`` (a second random variable), so Eq. (28) is no longer a
  one-variable transformation. Only without sliding (``v_t = 0``: ``Omega = 0``, no
  horizontal velocity) is it the paper's closed form, which is what these functions
  return for ``contact="rough"`` with ``Omega_x = 0``; with ``Omega_x != 0`` (and in
  :func:`monte_carlo_sec33`, whose spin grows after the first impact) they raise
  ParameterError: the rough law is Monte Carlo only (``model.bounce`` /
  ``model.rough_bounce`` with ``contact="rough"``, ``bouncelab simulate``).

The statistical rough sphere (``model.rough.StatisticalRoughSphere``, Eqs. (11)–(15))
only draws the contact vector; the law is applied by the engine's impact solver, so
a simulation follows the scene's ``[ball] contact`` under every law.

References
----------
Seed paper Eqs. (12), (15), (19), (21)–(34), Sec. 3.3.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from model.cor import BETA_DEFAULT, eps_pade14
from model.cor import _positive as _pos
from model.errors import ParameterError
from model.impact import LAW_FRICTIONLESS, LAW_ROUGH, contact_law_code


def _c_m2(R, rho, contact, *, sliding):
    """``c`` of the closed form (m^2): ``I + r_z^2`` (paper), ``I`` (frictionless).

    ``contact="rough"`` has this closed form only without sliding (``Omega_x = 0``).
    """
    law = contact_law_code(contact)
    if law == LAW_ROUGH and sliding:
        raise ParameterError(
            "contact='rough': p_eps has no closed form for a sliding contact "
            "(Omega_x != 0); it is Monte Carlo only (model.bounce / bouncelab simulate)"
        )
    I = 0.4 * R * R
    return I if law == LAW_FRICTIONLESS else I + (R + rho) ** 2


class _Geometry:
    """Validated parameters of the analytic model."""

    def __init__(
        self, V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact
    ):
        self.v = _pos("V_mps", V_mps)
        try:
            self.w = float(Omega_x_radps)
        except (TypeError, ValueError):
            raise ParameterError(
                f"Omega_x_radps: must be a number, got {Omega_x_radps!r}"
            ) from None
        if not math.isfinite(self.w):
            raise ParameterError(f"Omega_x_radps: must be finite, got {Omega_x_radps!r}")
        self.lam = _pos("lam_per_m2", lam_per_m2)
        R = _pos("radius_m", radius_m)
        rho = _pos("asperity_radius_m", asperity_radius_m)
        if rho >= R:
            raise ParameterError(f"asperity_radius_m: must be < radius_m, got {rho:g} >= {R:g}")
        if eps_n is None:
            eps_n = eps_pade14(self.v, beta=beta)
        eps_n = float(eps_n)
        if not (0.0 <= eps_n <= 1.0):
            raise ParameterError(f"eps_n: must be in [0, 1], got {eps_n!r}")
        self.eps_n = eps_n
        self.a = 1.0 + eps_n
        self.c = _c_m2(R, rho, contact, sliding=self.w != 0.0)
        self.Q = self.a * self.c
        self.R, self.rho = R, rho

    def roots(self, t):
        """D(t) and the roots x_-, x_+ (NaN where not real or t <= -1)."""
        t = np.asarray(t, dtype=np.float64)
        v, w, c, Q = self.v, self.w, self.c, self.Q
        D = Q * Q * w * w + 4.0 * c * v * v * (1.0 + t) * (self.eps_n - t)
        ok = (t > -1.0) & (D >= 0.0)
        sq = np.sqrt(np.where(ok, D, 0.0))
        A2 = 2.0 * (1.0 + t) * v
        A2 = np.where(ok, A2, 1.0)
        # numerically stable pair: x+ x- = c (t - eps_n) / (1 + t)
        xp = np.where(ok, (-Q * w + sq) / A2, np.nan)
        xm = np.where(ok, (-Q * w - sq) / A2, np.nan)
        prod = c * (t - self.eps_n) / np.where(ok, 1.0 + t, 1.0)
        big_p = np.abs(xp) >= np.abs(xm)
        with np.errstate(divide="ignore", invalid="ignore"):
            xm = np.where(ok & big_p & (xp != 0), prod / xp, xm)
            xp = np.where(ok & ~big_p & (xm != 0), prod / xm, xp)
        return D, xm, xp

    def g(self, x):
        x = np.asarray(x, dtype=np.float64)
        return -1.0 + self.Q * (self.v - self.w * x) / (self.v * (x * x + self.c))


def _geom(V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact):
    return _Geometry(
        V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact
    )


def _valid_t(t):
    try:
        a = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"t: must be numbers, got {t!r}") from None
    if np.isnan(a).any():
        raise ParameterError("t: contains NaN")
    return a


def eps_pdf(
    t,
    *,
    V_mps,
    lam_per_m2,
    radius_m,
    asperity_radius_m,
    Omega_x_radps=0.0,
    beta=BETA_DEFAULT,
    eps_n=None,
    contact="paper",
):
    """Probability density p_eps(t) of the COR of a rough sphere, Eqs. (28)–(32).

    Parameters
    ----------
    t : array_like
        COR values at which to evaluate (any shape; outside the support the density is 0).
    V_mps : float
        Impact speed of the centre of mass, m/s (> 0).
    lam_per_m2 : float
        Asperity density ``lambda = N / (4 pi R^2)``, 1/m^2.
    radius_m, asperity_radius_m : float
        ``R`` and ``rho``, m.
    Omega_x_radps : float, optional
        Pre-impact angular velocity component of Eq. (27), rad/s.
    beta : float, optional
        Constant of Eq. (9) for ``eps_n(V)``; ignored if ``eps_n`` is given.
    eps_n : float, optional
        Microscopic normal COR to use instead of Eq. (9).
    contact : {"paper", "frictionless", "rough"}, optional
        Contact law (module docstring): "paper" (the seed's), "frictionless" (``c = I``),
        "rough" only with ``Omega_x = 0`` (then equal to "paper").

    Returns
    -------
    pdf : ndarray, shape of ``t``
        Finite everywhere except exactly at the square-root edge ``t_max`` for
        ``Omega_x < 0`` (there ``inf``); never NaN.

    References
    ----------
    Seed paper Eqs. (15), (23), (27)–(32); derivation in the module docstring.
    """
    t = _valid_t(t)
    G = _geom(V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact)
    D, xm, xp = G.roots(t)
    pl = math.pi * G.lam
    out = np.zeros(t.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(D, 0.0))
        for x in (xm, xp):
            good = np.isfinite(x) & (x >= 0.0)
            xs = np.where(good, x, 0.0)
            term = 2.0 * pl * xs * np.exp(-pl * xs * xs) * G.v * (xs * xs + G.c)
            val = np.where(good & (sq > 0), term / np.where(sq > 0, sq, 1.0), 0.0)
            val = np.where(good & (sq == 0) & (term > 0), np.inf, val)
            out += val
    return out if out.ndim else float(out)


def eps_cdf(
    t,
    *,
    V_mps,
    lam_per_m2,
    radius_m,
    asperity_radius_m,
    Omega_x_radps=0.0,
    beta=BETA_DEFAULT,
    eps_n=None,
    contact="paper",
):
    """Cumulative distribution P(eps <= t) of :func:`eps_pdf`, in closed form.

    Same parameters as :func:`eps_pdf` (including ``contact``); returns values in [0, 1],
    non-decreasing in t.
    """
    t = _valid_t(t)
    G = _geom(V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact)
    D, xm, xp = G.roots(t)
    pl = math.pi * G.lam

    def surv(x):  # P(r_xy >= x) for x >= 0
        return np.exp(-pl * np.where(np.isfinite(x), np.maximum(x, 0.0), 0.0) ** 2)

    out = np.where(t <= -1.0, 0.0, 1.0)
    below = (t > -1.0) & (t < G.eps_n) & (D >= 0)
    out = np.where(below, surv(xp), out)
    two = (t >= G.eps_n) & (D >= 0) & (G.w < 0)
    out = np.where(two, 1.0 - surv(xm) + surv(xp), out)
    out = np.clip(out, 0.0, 1.0)
    return out if out.ndim else float(out)


def eps_support(
    *,
    V_mps,
    lam_per_m2,
    radius_m,
    asperity_radius_m,
    Omega_x_radps=0.0,
    beta=BETA_DEFAULT,
    eps_n=None,
    contact="paper",
):
    """(lower, upper) end of the support: -1 and ``max_x g(x)`` (``eps_n`` if ``Omega_x >= 0``)."""
    G = _geom(V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact)
    if G.w >= 0:
        return -1.0, G.eps_n
    # D(t) = 0: 4 c v^2 (1+t)(eps_n - t) = -Q^2 w^2  ->  t^2 + (1 - eps_n) t - eps_n - K = 0
    K = G.Q**2 * G.w**2 / (4.0 * G.c * G.v**2)
    b = 1.0 - G.eps_n
    return -1.0, 0.5 * (-b + math.sqrt(b * b + 4.0 * (G.eps_n + K)))


def eps_sample(
    rng,
    size,
    *,
    V_mps,
    lam_per_m2,
    radius_m,
    asperity_radius_m,
    Omega_x_radps=0.0,
    beta=BETA_DEFAULT,
    eps_n=None,
    contact="paper",
):
    """Draws from p_eps: ``eps = g(r_xy)`` with ``r_xy`` by inversion of Eq. (14).

    This is the inverse-CDF method of p_eps itself when g is monotone (``Omega_x >= 0``:
    ``eps = g(x(1 - u))`` is the quantile function), and the exact push-forward of the
    Rayleigh law in every case.
    """
    G = _geom(V_mps, Omega_x_radps, lam_per_m2, radius_m, asperity_radius_m, beta, eps_n, contact)
    u = rng.random(int(size))
    x = np.sqrt(-np.log1p(-u) / (math.pi * G.lam))
    return G.g(x)


def omega_x_spread(*, V_mps, eps, lam_per_m2, radius_m, asperity_radius_m, contact="paper"):
    """Standard deviation (rad/s) of the change of Omega_x in one impact, Eqs. (33)–(34).

    ``sigma = v (1 + eps) / (c sqrt(2 pi lambda))``, ``I = 2R^2/5``, ``c = I + r_z^2``
    with ``|r_z| = R + rho`` for ``contact="paper"``, ``c = I`` for "frictionless"
    (re-derived; see module docstring; "rough" has no closed form). Vectorised over V
    and eps.
    """
    V = np.asarray(V_mps, dtype=float)
    e = np.asarray(eps, dtype=float)
    if np.isnan(V).any() or np.isnan(e).any() or np.any(V < 0):
        raise ParameterError("V_mps, eps: must be finite with V >= 0")
    lam = _pos("lam_per_m2", lam_per_m2)
    R = _pos("radius_m", radius_m)
    rho = _pos("asperity_radius_m", asperity_radius_m)
    c = _c_m2(R, rho, contact, sliding=True)
    return V * (1.0 + e) / (c * math.sqrt(2.0 * math.pi * lam))


def monte_carlo_sec33(
    *,
    rng,
    n_sequences=100_000,
    V0_mps=1.0,
    V_stop_mps=0.1,
    n_asperities=1e6,
    radius_m=0.003,
    asperity_radius_m=5e-7,
    beta=BETA_DEFAULT,
    max_impacts=10_000,
    contact="paper",
):
    """Monte Carlo of seed paper Sec. 3.3: bounce sequences with eps drawn from p_eps.

    Every sequence starts at impact speed ``V0_mps`` (a number, or one per sequence)
    with ``Omega_x = 0``; at each impact
    ``eps`` is drawn from p_eps(V, Omega_x) (:func:`eps_sample`), the next impact speed
    is ``eps V`` (Eq. (1) and Eq. (26): the z-velocity changes, flights are ballistic
    without drag, so the next impact is at the launch speed), and ``Omega_x`` receives
    a normal increment of standard deviation :func:`omega_x_spread` (Eqs. (33)–(34)).
    A sequence ends when the speed falls below ``V_stop`` (or ``eps <= 0``).
    ``contact``: "paper" (the seed's) or "frictionless" (module docstring); "rough" is
    not a closed form once the spin is non-zero (ParameterError).

    Returns
    -------
    pandas.DataFrame
        Columns ``sequence, i, V_mps, eps, Omega_x_radps`` (pre-impact Omega_x).

    References
    ----------
    Seed paper Sec. 3.3 (Fig. 11): R = 3 mm, 10^6 asperities, rho = 5e-4 mm.
    """
    n = int(n_sequences)
    if n < 1:
        raise ParameterError(f"n_sequences: must be >= 1, got {n_sequences!r}")
    V0 = np.asarray(V0_mps, dtype=float)
    if V0.ndim == 0:
        V0 = np.full(n, _pos("V0_mps", V0_mps))
    if V0.shape != (n,) or not (np.all(np.isfinite(V0)) and np.all(V0 > 0)):
        raise ParameterError(f"V0_mps: must be > 0, a number or one per sequence ({n})")
    Vs = _pos("V_stop_mps", V_stop_mps)
    R = _pos("radius_m", radius_m)
    rho = _pos("asperity_radius_m", asperity_radius_m)
    N = _pos("n_asperities", n_asperities)
    lam = N / (4.0 * math.pi * R * R)
    c = _c_m2(R, rho, contact, sliding=True)
    pl = math.pi * lam
    V = V0.copy()
    W = np.zeros(n)
    alive = np.arange(n)
    out_seq, out_i, out_V, out_e, out_W = [], [], [], [], []
    for i in range(1, int(max_impacts) + 1):
        if alive.size == 0:
            break
        v, w = V[alive], W[alive]
        a = 1.0 + eps_pade14(v, beta=beta)
        x = np.sqrt(-np.log1p(-rng.random(alive.size)) / pl)
        e = -1.0 + a * c * (v - w * x) / (v * (x * x + c))
        out_seq.append(alive)
        out_i.append(np.full(alive.size, i))
        out_V.append(v)
        out_e.append(e)
        out_W.append(w)
        sig = v * (1.0 + e) / (c * math.sqrt(2.0 * pl))
        W[alive] = w + sig * rng.standard_normal(alive.size)
        V[alive] = e * v
        alive = alive[(V[alive] >= Vs) & (e > 0)]
    df = pd.DataFrame(
        {
            "sequence": np.concatenate(out_seq),
            "i": np.concatenate(out_i),
            "V_mps": np.concatenate(out_V),
            "eps": np.concatenate(out_e),
            "Omega_x_radps": np.concatenate(out_W),
        }
    )
    return df.sort_values(["sequence", "i"], kind="stable").reset_index(drop=True)
