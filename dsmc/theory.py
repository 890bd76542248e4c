r"""Kinetic theory of the homogeneous cooling state: Haff's law and its generalisations.

Units and conventions (used throughout ``dsmc``)
------------------------------------------------
Granular temperature in energy units, ``T = m <v^2>/3`` (seed paper Eq. (40)); particle
mass ``m``, diameter ``sigma``, number density ``n``. The defaults ``m = 1``,
``n sigma^2 = 1``, ``T0 = 1`` make lengths in units of ``1/(n sigma^2)`` (the mean free
path is ``1/(sqrt(2) pi n sigma^2)``) and times in ``1/(n sigma^2 sqrt(T0/m))``. Every
formula below keeps ``n sigma^2`` (argument ``n_sigma2``) and ``m`` explicit.

Derivation of the cooling rate (Maxwellian approximation, seed paper Eqs. (41)–(46))
------------------------------------------------------------------------------------
A collision with unit vector ``e`` and normal relative velocity ``g_n = e . v12`` changes
the kinetic energy by ``dE = -(1 - eps^2) (m/4) g_n^2`` (Eq. (42) with the reduced mass
``m/2``; exact for Eq. (35), any real ``eps``). The rate of collisions per volume with
``e`` in ``de`` is ``(1/2) sigma^2 f(v1) f(v2) Theta(g_n) g_n dv1 dv2 de`` (Eq. (43), the 1/2
against double counting). For ``f`` Maxwellian, ``v12`` is Gaussian with variance
``s^2 = 2T/m`` per component, and by isotropy ``int de Theta(g_n) F(g_n)`` averaged over
``v12`` equals ``4 pi <Theta(u) F(u)>`` with ``u`` one Gaussian component. Hence the
energy loss per volume ``W = (1/2) n^2 sigma^2 (m/4) 4 pi int_0^inf u^3 phi(u) h(u) du``
with ``phi`` the N(0, s^2) density and ``h(u) = <1 - eps^2>(u)`` (the average over the
COR distribution at normal speed ``u``). With ``(3/2) n dT/dtau = -W``::

    dT/dtau = -Gamma(T),   Gamma(T) = (pi/3) n sigma^2 m  int_0^inf u^3 phi(u) h(u) du
            = (pi/3) n sigma^2 m s^3/sqrt(2 pi) * I(T),
      I(T)  = int_0^inf x^3 exp(-x^2/2) h(s x) dx,          s = sqrt(2T/m)

(:func:`cooling_rate`; ``I`` by adaptive quadrature, :func:`scipy.integrate.quad_vec`).

Constant eps (Haff's law)
~~~~~~~~~~~~~~~~~~~~~~~~~
``h = 1 - eps^2``, ``I = 2 (1 - eps^2)``: ``Gamma = (4/3)(1 - eps^2) n sigma^2 sqrt(pi/m)
T^(3/2)``; integrating ``dT/dtau = -A T^(3/2)`` gives ``T = T0/(1 + tau/tau0)^2`` with::

    1/tau0 = (A/2) sqrt(T0) = (2/3) (1 - eps^2) n sigma^2 sqrt(pi T0/m) (1 + 3 a2/16)

where the last factor is the first Sonine correction of the homogeneous cooling state,
``f = f_Maxwell [1 + a2 S2(c^2)]``, which multiplies the cooling rate by ``1 + 3 a2/16``
with (van Noije & Ernst 1998; Brilliantov & Pöschel 2004, Sec. 7)::

    a2 = 16 (1 - eps)(1 - 2 eps^2) / (81 - 17 eps + 30 eps^2 (1 - eps))

(a2 = -0.0146 at eps = 0.9: a 0.27 % correction; a2 = +0.0525 at eps = 0.5: 0.98 %).
The DSMC starts Maxwellian (a2 = 0) and relaxes to this a2 within a few collisions per
particle; the Sonine factor describes the late-time slope.

Power-law inelasticity
~~~~~~~~~~~~~~~~~~~~~~
If ``h(g_n) = 2 delta g_n^eta`` (``1 - eps^2 ~ 2 (1 - eps)`` for nearly elastic particles),
``I = 2 delta s^eta 2^(1+eta/2) Gamma(2 + eta/2)`` and ``Gamma(T) = B T^((3+eta)/2)`` with::

    B = (sqrt(pi)/3) 4^((3+eta)/2) Gamma(2 + eta/2) n sigma^2 delta m^(-(1+eta)/2)

(check: eta = 0, delta = (1-eps^2)/2 gives A above). Integrating ``dT/dtau = -B T^(1+a)``,
``a = (1+eta)/2``: ``T^(-a) = T0^(-a) + a B tau``, i.e. ::

    T = T0 (1 + tau/tau1)^(-2/(1+eta)),   1/tau1 = ((1+eta)/2) B T0^((1+eta)/2)

Viscoelastic (eta = 1/5): Eq. (9) gives ``1 - eps = C1 beta g_n^(1/5) + O(g_n^(2/5))``,
C1 = 1.15345, so ``delta = C1 beta`` and ``1/tau1 = (3/5)(sqrt(pi)/3) 4^(8/5) Gamma(21/10)
C1 beta n sigma^2 (T0/m)^(3/5) = 3.409 * 1.15345 beta ... = 3.932 beta n sigma^2
(T0/m)^(3/5)``: the number 3.932 of the issue is confirmed (it assumes the Padé is evaluated
at the relative normal speed ``g_n``, as the kernel does). The exponent is 5/3.

Stochastic COR (seed paper Eqs. (48)–(52))
~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~
``h = <1 - eps^2> = 1 - <eps>^2 - Var eps`` with ``<eps> = eps_max - sigma_m + sigma_p``
(Eq. (48)) and ``Var eps = sigma_m^2 + sigma_p^2`` for the ALD of Eq. (47): the width
enters, not only the mean. With ``<eps> = 1 - delta* V^(4/25)`` and a variance of higher
order in V, ``h ~ 2 delta* g_n^(4/25)``: eta = 4/25, exponent ``k = 2/(1 + 4/25) = 50/29``
(Eq. (52)) and from the formula above (re-derived; Eqs. (50)–(51) are garbled in the text)::

    1/tau1 = (29/50)(sqrt(pi)/3) 4^(79/50) Gamma(52/25) delta* n sigma^2 (T0/m)^(29/50)
           = 3.1747 delta* n sigma^2 (T0/m)^(29/50)        (= 0.1688 for delta* = 0.05317)

Our prefactor factorises as ``(29/50)(27/25)(8/3) 2^(4/25) Gamma(27/25) sqrt(pi)``; the
rational ``4176/15625 = (29/50)(27/25)(32/75)`` legible in the paper's Eq. (51) shares the
first factors (``32/75 = (8/3)(4/25)``); the remaining factors of Eq. (51) could not be read
reliably and are not used. The DSMC test checks our form. For a calibration the theory
curve integrates ``dT/dtau = -Gamma(T)`` with the full ``h`` (mean and width at every
speed) numerically (:func:`theory_temperature`); ``eta`` (hence ``k = 2/(1+eta)``) is the
small-speed exponent of ``h`` (:meth:`dsmc.laws.CorModel.small_speed_law`).

References
----------
Seed paper (Gunkelmann et al.), Eqs. (35)–(52).
P. K. Haff, J. Fluid Mech. 134, 401 (1983).
N. V. Brilliantov and T. Pöschel, *Kinetic Theory of Granular Gases* (Oxford, 2004), Ch. 6–7.
T. P. C. van Noije and M. H. Ernst, Granular Matter 1, 57 (1998).
T. Schwager and T. Pöschel, Phys. Rev. E 57, 650 (1998).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, interpolate, special

from model.errors import ParameterError

_LN_STEP = 0.01  # grid step in ln T for the numeric theory: interpolation error << 1e-6


def _check_units(T0, n_sigma2, m):
    for name, x in (("T0", T0), ("n_sigma2", n_sigma2), ("m", m)):
        if not (isinstance(x, (int, float, np.floating)) and math.isfinite(x) and x > 0):
            raise ParameterError(f"{name}: must be a finite number > 0, got {x!r}")


def sonine_a2(eps):
    """Second Sonine coefficient a2 of the homogeneous cooling state, constant ``eps``.

    ``a2 = 16 (1-eps)(1-2 eps^2) / (81 - 17 eps + 30 eps^2 (1-eps))`` (3-D hard spheres).

    References
    ----------
    van Noije & Ernst (1998); Brilliantov & Pöschel (2004), Eq. (7.12).
    """
    e = float(eps)
    return 16.0 * (1.0 - e) * (1.0 - 2.0 * e * e) / (81.0 - 17.0 * e + 30.0 * e * e * (1.0 - e))


def haff_tau0(eps, *, T0=1.0, n_sigma2=1.0, m=1.0, sonine=True):
    """Haff time scale ``tau0`` of ``T = T0/(1 + tau/tau0)^2`` (module docstring).

    ``1/tau0 = (2/3)(1 - eps^2) n sigma^2 sqrt(pi T0/m) (1 + 3 a2/16)``; ``sonine=False``
    drops the last factor. Returns ``inf`` for ``eps = +-1`` (no cooling).

    References
    ----------
    Haff (1983); Brilliantov & Pöschel (2004); seed paper Eq. (37).
    """
    _check_units(T0, n_sigma2, m)
    rate = (2.0 / 3.0) * (1.0 - eps**2) * n_sigma2 * math.sqrt(math.pi * T0 / m)
    if sonine:
        rate *= 1.0 + 3.0 * sonine_a2(eps) / 16.0
    return math.inf if rate == 0 else 1.0 / rate


def haff_temperature(tau, *, eps, T0=1.0, n_sigma2=1.0, m=1.0, sonine=True):
    """Haff's law ``T0/(1 + tau/tau0)^2`` at times ``tau`` (array)."""
    t0 = haff_tau0(eps, T0=T0, n_sigma2=n_sigma2, m=m, sonine=sonine)
    return T0 / (1.0 + np.asarray(tau, dtype=float) / t0) ** 2


def power_law_tau1(delta, eta, *, T0=1.0, n_sigma2=1.0, m=1.0):
    """``tau1`` of ``T = T0 (1 + tau/tau1)^(-2/(1+eta))`` for ``<1 - eps^2> = 2 delta g_n^eta``.

    ``1/tau1 = ((1+eta)/2) B T0^((1+eta)/2)``,
    ``B = (sqrt(pi)/3) 4^((3+eta)/2) Gamma(2 + eta/2) n sigma^2 delta m^(-(1+eta)/2)``
    (derived in the module docstring; viscoelastic: 3.932 beta n sigma^2 (T0/m)^(3/5)).
    """
    _check_units(T0, n_sigma2, m)
    B = (math.sqrt(math.pi) / 3.0) * 4.0 ** ((3.0 + eta) / 2.0) * special.gamma(2.0 + eta / 2.0)
    rate = (1.0 + eta) / 2.0 * B * n_sigma2 * delta * (T0 / m) ** ((1.0 + eta) / 2.0)
    return math.inf if rate == 0 else 1.0 / rate


def exponent_theory(cor, *, from_ald=False):
    """Asymptotic exponent ``k`` of ``T ~ tau^(-k)``: ``2/(1 + eta)`` (2, 5/3, 50/29, ...).

    ``eta`` from :meth:`dsmc.laws.CorModel.small_speed_law` (for a calibration: its mean
    law's eta, or with ``from_ald=True`` the small-speed limit of the sampled ALD).
    """
    delta, eta = cor.small_speed_law(from_ald=from_ald)
    return 2.0 / (1.0 + eta)


def tau0_theory(cor, *, T0=1.0, n_sigma2=1.0, m=1.0):
    """Leading-order time scale of ``T0/(1 + tau/tau0)^k``.

    Constant: Haff with the Sonine correction; otherwise :func:`power_law_tau1` with the
    small-speed ``(delta, eta)`` of the law (viscoelastic: ``delta = C1 beta``).
    """
    if cor.kind == "constant":
        return haff_tau0(cor.eps, T0=T0, n_sigma2=n_sigma2, m=m)
    delta, eta = cor.small_speed_law()
    return power_law_tau1(delta, eta, T0=T0, n_sigma2=n_sigma2, m=m)


def cooling_rate(T, cor, *, n_sigma2=1.0, m=1.0, sonine=True):
    """``Gamma(T) = -dT/dtau`` in the Maxwellian approximation (module docstring).

    Parameters
    ----------
    T : float or array_like
        Temperatures (energy units), > 0.
    cor : dsmc.laws.CorModel
        The COR law; ``h(g_n) = <1 - eps^2>`` from :meth:`CorModel.mean_one_minus_eps2`.
    sonine : bool
        For constant ``eps``, multiply by ``1 + 3 a2/16``.

    Returns
    -------
    Gamma : ndarray
        Same shape as ``T`` (at least 1-D).
    """
    T = np.atleast_1d(np.asarray(T, dtype=float))
    s = np.sqrt(2.0 * T / m)
    pref = (math.pi / 3.0) * n_sigma2 * m * s**3 / math.sqrt(2.0 * math.pi)
    if cor.kind == "constant":
        I = 2.0 * (1.0 - cor.eps**2) * (1.0 + (3.0 * sonine_a2(cor.eps) / 16.0 if sonine else 0.0))
        return pref * I

    def f(x):
        return x**3 * math.exp(-0.5 * x * x) * cor.mean_one_minus_eps2(s * x)

    # x = u/s up to 14: the Gaussian weight there is e^-98, far below the 1e-12 tolerance
    I, _ = integrate.quad_vec(f, 0.0, 14.0, epsabs=0.0, epsrel=1e-11, limit=400)
    return pref * I


def theory_temperature(tau, cor, *, T0=1.0, n_sigma2=1.0, m=1.0, sonine=True):
    """Numeric solution of ``dT/dtau = -Gamma(T)``, ``T(0) = T0``, at times ``tau``.

    Constant ``eps``: Haff's law (closed form). Otherwise ``tau(T) = int_T^T0 dT'/Gamma(T')``
    is integrated on a grid of step 0.01 in ``ln T`` (cumulative Simpson) and inverted by
    monotone (PCHIP) interpolation of ``ln T`` against ``ln(tau + tau_c)``, ``tau_c =
    T0/Gamma(T0)`` (a straight line for power laws); relative accuracy better than 1e-6.

    Parameters
    ----------
    tau : array_like
        Times >= 0 (units of the module docstring).
    cor : dsmc.laws.CorModel

    Returns
    -------
    T : ndarray
        Same shape as ``tau``.
    """
    _check_units(T0, n_sigma2, m)
    tau = np.asarray(tau, dtype=float)
    if cor.kind == "constant":
        return haff_temperature(tau, eps=cor.eps, T0=T0, n_sigma2=n_sigma2, m=m, sonine=sonine)
    tmax = float(np.max(tau, initial=0.0))
    lnT0 = math.log(T0)
    ln_grid = np.array([lnT0])
    tau_grid = np.array([0.0])
    while tau_grid[-1] < tmax:
        # extend by 10 decades of T at a time until the grid covers max(tau)
        new = ln_grid[-1] - _LN_STEP * np.arange(0, int(23.0 / _LN_STEP) + 1)
        Tn = np.exp(new)
        y = Tn / cooling_rate(Tn, cor, n_sigma2=n_sigma2, m=m)  # dtau/dlnT (with a sign)
        if not np.all(np.isfinite(y) & (y > 0)):
            raise ParameterError("theory: the cooling rate is not > 0 at some temperature")
        cum = integrate.cumulative_simpson(y, x=-new, initial=0.0)
        ln_grid = np.concatenate([ln_grid, new[1:]])
        tau_grid = np.concatenate([tau_grid, tau_grid[-1] + cum[1:]])
        if ln_grid[-1] < lnT0 - 700:
            raise ParameterError("theory: times beyond 300 decades of cooling are not supported")
    # ln T is a smooth (for power laws linear) function of ln(tau + tau_c), tau_c the initial
    # cooling time T0/Gamma(T0): interpolate in that variable, from tau = 0 on
    tau_c = T0 / cooling_rate(T0, cor, n_sigma2=n_sigma2, m=m)[0]
    spline = interpolate.PchipInterpolator(np.log(tau_grid + tau_c), ln_grid)
    out = np.exp(spline(np.log(np.clip(tau, 0.0, None) + tau_c)))
    return out
