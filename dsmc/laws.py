"""The COR laws a DSMC run can use, shared by the kernel and the theory.

A :class:`CorModel` is one of

* ``constant``: ``eps`` fixed, ``-1 < eps <= 1`` (``eps = 1`` is elastic: T stays constant;
  ``eps <= -1`` would let particles pass through each other and is refused);
* ``viscoelastic``: ``eps = eps_pade14(g_n, beta)``, seed paper Eq. (9);
* ``stochastic``: ``eps`` drawn per collision from the asymmetric Laplace distribution of
  Eq. (47) with ``eps_max(g_n), sigma_m(g_n), sigma_p(g_n)`` from a calibration
  (:mod:`model.calibration`).

Which speed enters the COR. The paper's Eq. (9) and its calibration are measured for a ball
hitting a plate at normal speed ``V``. In the gas we evaluate the same laws at the normal
relative speed of the pair, ``g_n = |e . (v_i - v_j)|`` (not ``g_n/2``): in the frame of
one particle the other approaches its surface at ``g_n``, and the viscoelastic theory gives
the pair COR as a function of the relative normal impact speed with a material constant
``beta`` that already contains the (reduced) mass. Kernel and theory use the same ``g_n``.
In the default DSMC units (``m = 1``, ``T0 = 1``, ``n sigma^2 = 1``) ``g_n`` is a number that is
read as m/s by the laws, as in the paper's DSMC (``T0 = 1``).

References
----------
Seed paper Eqs. (9), (35), (47); T. Schwager and T. Pöschel, Phys. Rev. E 57, 650 (1998).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from model import calibration as cal
from model.constants import C1_SERIES, PADE14_DEN, PAPER_BETA
from model.cor import BETA_DEFAULT, eps_pade14
from model.errors import ParameterError

KIND_CODES = {"constant": 0, "viscoelastic": 1, "stochastic": 2}


@dataclass(frozen=True)
class CorModel:
    """A COR law for the DSMC and the theory (build with the ``constant``/... helpers)."""

    kind: str
    eps: float = 1.0
    beta: float = BETA_DEFAULT
    calibration: dict | None = field(default=None, compare=False)

    @property
    def label(self):
        if self.kind == "constant":
            return f"constant eps = {self.eps:g}"
        if self.kind == "viscoelastic":
            return f"viscoelastic, beta = {self.beta:g}"
        src = (self.calibration or {}).get("source", {})
        return "stochastic (" + str(src.get("reference", src.get("file", "calibration"))) + ")"

    def mean_one_minus_eps2(self, g_n):
        """``<1 - eps^2>`` at normal relative speed ``g_n`` (array): ``1 - <eps>^2 - Var eps``."""
        g = np.abs(np.asarray(g_n, dtype=float))
        if self.kind == "constant":
            return np.full_like(g, 1.0 - self.eps**2)
        if self.kind == "viscoelastic":
            e = eps_pade14(g, beta=self.beta)
            return 1.0 - e**2
        om, var = _ald_inelasticity(self.calibration, g)
        return om * (2.0 - om) - var

    def small_speed_law(self, *, from_ald=False):
        """``(delta, eta)`` of ``<1 - eps^2> ~ 2 delta g_n^eta`` as ``g_n -> 0``.

        Stochastic COR with a power-law ``mean`` law ``1 - delta V^eta`` (the paper's form, and
        what ``bouncelab fit`` writes): that law's ``(delta, eta)`` — "the calibration's eta" —
        unless ``from_ald``. With ``from_ald=True`` (or another mean form) the exponent is
        the true small-speed limit of the ALD the kernel samples (below). The two agree for the
        paper's calibration (Eq. (48) built in); for four independently fitted laws they may
        not: the width laws, extrapolated far below the fitted speeds, can dominate
        ``1 - <eps>`` as g -> 0 (e.g. ``sigma_m ~ V^0.05``), although over any simulated window
        the mean law describes the gas (compare ``k_theory_window`` in ``bouncelab cool``).

        Constant: ``(1 - eps^2)/2, 0``; viscoelastic: ``(C1 beta, 1/5)`` with C1 = 1.15345
        (``1 - eps ~ C1 beta g^(1/5)``, ``1 - eps^2 ~ 2 (1 - eps)``); stochastic: ``eta`` is
        the log-slope of ``<1 - eps^2> = 1 - <eps>^2 - Var eps`` of the ALD between
        ``g_n = 1e-200`` and ``1e-190`` (evaluated without cancellation) and ``delta`` follows
        from its value there. For the paper's calibration this is 4/25 (mean law
        1 - 0.05317 V^(4/25)).
        """
        if self.kind == "constant":
            return (1.0 - self.eps**2) / 2.0, 0.0
        if self.kind == "viscoelastic":
            return C1_SERIES * self.beta, 0.2
        mean = self.calibration["laws"]["mean"]
        mp = mean["params"]
        clamped = self.calibration.get("extrapolation", {}).get("mode") == "clamp"
        if clamped:
            # below the calibrated range the ALD of its lowest speed: a constant COR
            h = float(self.mean_one_minus_eps2(np.array([0.0]))[0])
            if not h > 0:
                raise ParameterError(
                    "calibration: <1 - eps^2> at the lowest calibrated speed is not > 0; "
                    "the clamped gas does not cool"
                )
            return h / 2.0, 0.0
        if not from_ald and mean["form"] in ("power_mean", "power") and "delta" in mp:
            return float(mp["delta"]), float(mp["eta"])
        # the kernel draws eps from the ALD (eps_max, sigma_m, sigma_p); its mean is Eq. (48)
        # whatever the calibration's separate `mean` law says, so the exponent comes from
        # the ALD. 1 - <eps> is formed without cancellation (_ald_inelasticity), so it can be
        # taken at g = 1e-200..1e-190 where the O(g^(eta' - eta)) corrections of the other
        # terms are negligible (1e-8 even for exponents only 0.04 apart).
        g = np.array([1e-200, 1e-190])
        h = self.mean_one_minus_eps2(g)
        if not np.all(h > 0):
            raise ParameterError(
                "calibration: <1 - eps^2> = 1 - <eps>^2 - Var eps is not > 0 as g_n -> 0 "
                "(the ALD widths grow faster than the mean inelasticity); no asymptotic "
                "cooling exponent"
            )
        eta = float(np.log(h[1] / h[0]) / np.log(g[1] / g[0]))
        delta = float(h[1] / (2.0 * g[1] ** eta))
        return delta, eta

    def kernel_args(self):
        """``(kind_code, eps, beta, codes, params)`` for :func:`dsmc.kernel` (njit arrays)."""
        if self.calibration is not None:
            codes, params = cal.kernel_arrays(self.calibration)
        else:
            codes, params = np.zeros(4, dtype=np.int64), np.zeros((4, 2))
        return KIND_CODES[self.kind], float(self.eps), float(self.beta), codes, params


def _one_minus(law, g):
    """``1 - value`` of an eps_max/mean law at speeds ``g``, without cancellation as g -> 0."""
    p = law["params"]
    form = law["form"]
    if form in ("power_mean", "power") and "delta" in p:
        return p["delta"] * g ** p["eta"]
    if form == "pade14":
        x = np.sqrt(p["beta"]) * g**0.1
        b1, b2, b3, b4 = PADE14_DEN[1:]  # Eq. (9); c1 = b1
        small = x <= 1.0  # below 1: the exact difference of numerator and denominator
        num = x * x * (b2 + x * (b3 + x * b4))
        out = num / (1.0 + x * b1 + num)
        return np.where(small, out, 1.0 - cal.evaluate(law, g))
    return 1.0 - cal.evaluate(law, g)  # constant, power, pade36: no small-g cancellation issue


def _ald_inelasticity(calibration, g):
    """``(1 - <eps>, Var eps)`` of the ALD at speeds ``g`` (Eq. (48)), accurate as g -> 0.

    ``1 - <eps> = (1 - eps_max) + sigma_m - sigma_p``; a width given by Eq. (48) (``eq48``) is
    formed from ``1 - mean`` and ``1 - eps_max`` so that nothing cancels at tiny speeds.
    """
    if calibration.get("extrapolation", {}).get("mode") == "clamp":
        g = np.clip(g, *calibration["V_range_mps"])
    laws = calibration["laws"]
    om_e = _one_minus(laws["eps_max"], g)
    if laws["sigma_m"]["form"] == "eq48":
        sp = cal.evaluate(laws["sigma_p"], g)
        om = _one_minus(laws["mean"], g)
        sm = om - om_e + sp
    elif laws["sigma_p"]["form"] == "eq48":
        sm = cal.evaluate(laws["sigma_m"], g)
        om = _one_minus(laws["mean"], g)
        sp = sm - om + om_e
    else:
        sm = cal.evaluate(laws["sigma_m"], g)
        sp = cal.evaluate(laws["sigma_p"], g)
        om = om_e + sm - sp
    return om, sm * sm + sp * sp


def constant(eps):
    """Constant COR ``eps`` in (-1, 1]."""
    try:
        e = float(eps)
    except (TypeError, ValueError):
        raise ParameterError(f"eps: must be a number, got {eps!r}") from None
    if not (-1.0 < e <= 1.0):
        raise ParameterError(
            f"eps: a constant COR must lie in (-1, 1] (1 = elastic, T stays constant), got {eps!r}"
        )
    return CorModel("constant", eps=e)


def viscoelastic(beta=BETA_DEFAULT):
    """Viscoelastic COR, Eq. (9) (Padé [1/4]) with material constant ``beta`` >= 0."""
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise ParameterError(f"beta: must be a number, got {beta!r}") from None
    if not (math.isfinite(b) and 0.0 < b < 10.0):
        raise ParameterError(
            f"beta: must be in (0, 10) s^(1/5) m^(-1/5) (paper: {PAPER_BETA}), got {beta!r}"
        )
    return CorModel("viscoelastic", beta=b)


def stochastic(calibration=None):
    """Stochastic COR from a calibration (default: :func:`model.calibration.paper_calibration`)."""
    c = cal.paper_calibration() if calibration is None else cal.validate_calibration(calibration)
    return CorModel("stochastic", calibration=c)
