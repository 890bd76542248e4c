"""The calibrated stochastic COR: the law that says which ALD an impact at speed V draws from.

One idea, the calibration as an object (seed paper Sec. 4.3.1): its file schema and
validation, the law forms, their evaluation (numpy, and njit for the DSMC kernel), the
seed paper's own calibration, and draws of bouncing data from a calibration. *Fitting* a
calibration to measured (V, eps) data is :mod:`model.calibrate`.

A *calibration* says, for every normal impact speed ``V``, which asymmetric Laplace
distribution (ALD, seed paper Eq. (47)) the COR ``eps`` of one impact is drawn from.
It is stored as JSON (``bouncelab fit`` writes it, ``bouncelab cool`` reads it)::

    {"schema": "bouncelab.calibration", "version": 1,
     "laws": {"eps_max": LAW, "sigma_m": LAW, "sigma_p": LAW, "mean": LAW},
     "V_range_mps": [lo, hi],          # speeds the calibration was measured over
     "source": {...}}                  # free-form provenance (file names, fit info)

    LAW = {"form": NAME, "params": {NAME: number, ...}, "errors": {NAME: number, ...}}

``errors`` holds one standard error per parameter (a subset of ``params``; may be
empty, ``null`` = unknown). The registry :data:`FORMS` of law forms (V in m/s):

================  =========================  ==========================================
form              params                     value
================  =========================  ==========================================
``constant``      ``value``                  ``value``
``pade14``        ``beta``                   Eq. (9), Padé [1/4] of ``model.cor``
``pade36``        ``beta``                   Padé [3/6] of ``model.cor``
``power_mean``    ``delta, eta``             ``1 - delta V^eta``  (the paper's <eps>)
``power``         ``a, b``                   ``a V^b``
``power``         ``delta, eta``             alias of ``power_mean`` (interfaces.md)
``eq48``          (none)                     derived from the three others by Eq. (48)
================  =========================  ==========================================

``eq48`` closes the system with Eq. (48), ``<eps> = eps_max - (sigma_m - sigma_p)``:
``sigma_m = eps_max - mean + sigma_p``, ``sigma_p = sigma_m - eps_max + mean``, or
``mean = eps_max - sigma_m + sigma_p``. At most one law of a calibration may be ``eq48``
(``eps_max`` may not). A new form needs an entry in :data:`FORMS` *and* a branch in
:func:`_law_scalar` (the njit evaluator the DSMC kernel calls).

The asymmetric Laplace distribution itself (Eq. (47): density, CDF, its inverse, draws,
moments, maximum-likelihood fit) is :mod:`model.laplace`; :func:`ald_params` here gives
its three parameters at a speed, for the njit code.

References
----------
Seed paper (Gunkelmann et al.), Eqs. (3), (9), (47), (48), (53), (54).
M. Montaine, M. Heckel, C. Kruelle, T. Schwager, T. Pöschel, Phys. Rev. E 84, 041306 (2011).
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numba import njit

from model.constants import PAPER_BETA
from model.cor import eps_pade14, eps_pade36, pade14_scalar, pade36_scalar
from model.errors import ParameterError
from model.laplace import ald_sample

SCHEMA = "bouncelab.calibration"
VERSION = 1
LAW_NAMES = ("eps_max", "sigma_m", "sigma_p", "mean")
# Outside V_range_mps a law is either used as fitted ("as_fitted") or held at its value at
# the nearer end of the range ("clamp": the COR distribution measured at the slowest/fastest
# impacts is assumed for slower/faster ones, which keeps every law physical wherever it
# was physical on the measured range).
EXTRAPOLATION_MODES = ("as_fitted", "clamp")

# The paper's defaults (seed paper Sec. 4.2, Eq. (49), and Eq. (9) with beta of Sec. 2.2)
PAPER_DELTA = 0.05317  # <eps> = 1 - delta V^eta, Eq. (49)
PAPER_ETA = 4.0 / 25.0
# Our choice (not in the paper): sigma_p = PAPER_SIGMA_P_RATIO * (1 - <eps>), see
# paper_calibration(); 0.25 keeps sigma_m > 0 for all V up to 1e6 m/s.
PAPER_SIGMA_P_RATIO = 0.25


@dataclass(frozen=True)
class LawForm:
    """One entry of the law registry: its njit code and parameter names (in order)."""

    code: int
    params: tuple[str, ...]
    description: str


FORMS: dict[str, tuple[LawForm, ...]] = {
    "constant": (LawForm(0, ("value",), "value"),),
    "pade14": (LawForm(1, ("beta",), "Eq. (9), Pade [1/4]"),),
    "pade36": (LawForm(5, ("beta",), "Pade [3/6], Mueller & Poeschel 2011"),),
    "power_mean": (LawForm(2, ("delta", "eta"), "1 - delta V^eta"),),
    "power": (
        LawForm(3, ("a", "b"), "a V^b"),
        LawForm(2, ("delta", "eta"), "1 - delta V^eta (alias of power_mean)"),
    ),
    "eq48": (LawForm(4, (), "Eq. (48) from the other three laws"),),
}
_EQ48 = 4


def _form_for(name, law):
    """The LawForm matching ``law``'s form name and parameter names."""
    form = law["form"]
    for lf in FORMS[form]:
        if set(lf.params) == set(law["params"]):
            return lf
    raise AssertionError("validated law without a matching form")  # pragma: no cover


# ----------------------------------------------------------------------------- validation


def _number(where, value, *, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}: must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{where}: must be finite, got {value!r}")
    return x


def _validate_law(name, law):
    where = f"laws.{name}"
    if not isinstance(law, dict):
        raise ParameterError(f"{where}: must be an object with 'form' and 'params', got {law!r}")
    unknown = set(law) - {"form", "params", "errors"}
    if unknown:
        raise ParameterError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed: form, params, errors"
        )
    form = law.get("form")
    if form not in FORMS:
        raise ParameterError(f"{where}.form: unknown form {form!r}; known forms: {sorted(FORMS)}")
    params = law.get("params", {})
    if not isinstance(params, dict):
        raise ParameterError(f"{where}.params: must be an object of numbers, got {params!r}")
    choices = FORMS[form]
    match = [lf for lf in choices if set(lf.params) == set(params)]
    if not match:
        want = " or ".join("{" + ", ".join(lf.params) + "}" for lf in choices)
        raise ParameterError(
            f"{where}.params: form {form!r} needs parameters {want}, got {sorted(params)}"
        )
    out_params = {k: _number(f"{where}.params.{k}", v) for k, v in params.items()}
    errors = law.get("errors", {})
    if errors is None:
        errors = {}
    if not isinstance(errors, dict):
        raise ParameterError(f"{where}.errors: must be an object of numbers, got {errors!r}")
    out_errors = {}
    for k, v in errors.items():
        if k not in params:
            raise ParameterError(
                f"{where}.errors.{k}: no parameter {k!r} in params {sorted(params)}"
            )
        e = _number(f"{where}.errors.{k}", v, allow_none=True)
        if e is not None and e < 0:
            raise ParameterError(f"{where}.errors.{k}: a standard error must be >= 0, got {v!r}")
        out_errors[k] = e
    if form in ("pade14", "pade36") and out_params["beta"] < 0:
        raise ParameterError(
            f"{where}.params.beta: must be >= 0 (s^(1/5) m^(-1/5)), got {params['beta']!r}"
        )
    return {"form": form, "params": out_params, "errors": out_errors}


def validate_calibration(d):
    """Check a calibration dict and return a normalised deep copy (floats, defaults filled).

    Parameters
    ----------
    d : dict
        A calibration in the ``bouncelab.calibration`` version-1 schema (module docstring).

    Returns
    -------
    calibration : dict
        The same content with numbers as floats and ``errors``/``source`` filled in.

    Raises
    ------
    ParameterError
        Naming the offending key: wrong schema or version, a missing law, an unknown form,
        wrong parameter names, non-finite numbers, more than one ``eq48`` law, a bad
        ``V_range_mps``, or ``sigma_m``/``sigma_p`` not > 0 (or ``eps_max``/``mean`` not
        finite) somewhere on ``V_range_mps``.

    References
    ----------
    Seed paper Eqs. (47), (48).
    """
    if not isinstance(d, dict):
        raise ParameterError(f"calibration: must be a JSON object, got {type(d).__name__}")
    if d.get("schema") != SCHEMA:
        raise ParameterError(f"schema: must be {SCHEMA!r}, got {d.get('schema')!r}")
    if d.get("version") != VERSION:
        raise ParameterError(
            f"version: only version {VERSION} is supported, got {d.get('version')!r}"
        )
    unknown = set(d) - {"schema", "version", "laws", "V_range_mps", "source", "extrapolation"}
    if unknown:
        raise ParameterError(f"calibration: unknown key(s) {sorted(unknown)}")
    laws = d.get("laws")
    if not isinstance(laws, dict):
        raise ParameterError(f"laws: must be an object with keys {list(LAW_NAMES)}, got {laws!r}")
    missing = [k for k in LAW_NAMES if k not in laws]
    if missing:
        raise ParameterError(f"laws: missing law(s) {missing}; need all of {list(LAW_NAMES)}")
    extra = set(laws) - set(LAW_NAMES)
    if extra:
        raise ParameterError(f"laws: unknown law(s) {sorted(extra)}; allowed: {list(LAW_NAMES)}")
    out_laws = {k: _validate_law(k, laws[k]) for k in LAW_NAMES}
    derived = [k for k in LAW_NAMES if out_laws[k]["form"] == "eq48"]
    if "eps_max" in derived:
        raise ParameterError(
            "laws.eps_max.form: 'eq48' is allowed only for sigma_m, sigma_p or mean"
        )
    if len(derived) > 1:
        raise ParameterError(f"laws: at most one law may be 'eq48', got {derived}")
    vr = d.get("V_range_mps")
    if not (isinstance(vr, (list, tuple)) and len(vr) == 2):
        raise ParameterError(f"V_range_mps: must be [lo, hi] in m/s, got {vr!r}")
    lo = _number("V_range_mps[0]", vr[0])
    hi = _number("V_range_mps[1]", vr[1])
    if not (0.0 <= lo < hi):
        raise ParameterError(f"V_range_mps: need 0 <= lo < hi (m/s), got {vr!r}")
    if hi < 1e-9 or hi > 1e6:
        raise ParameterError(
            f"V_range_mps: hi must be in 1e-9..1e6 m/s (impact speeds of a measurement), got {hi!r}"
        )
    source = d.get("source", {})
    if not isinstance(source, dict):
        raise ParameterError(f"source: must be an object, got {source!r}")
    ext = d.get("extrapolation", {"mode": "as_fitted"})
    if not isinstance(ext, dict):
        raise ParameterError(f"extrapolation: must be an object, got {ext!r}")
    if ext.get("mode", "as_fitted") not in EXTRAPOLATION_MODES:
        raise ParameterError(
            f"extrapolation.mode: must be one of {list(EXTRAPOLATION_MODES)}, "
            f"got {ext.get('mode')!r}"
        )
    out = {
        "schema": SCHEMA,
        "version": VERSION,
        "laws": out_laws,
        "V_range_mps": [lo, hi],
        "source": copy.deepcopy(source),
        "extrapolation": {**copy.deepcopy(ext), "mode": ext.get("mode", "as_fitted")},
    }
    V = np.geomspace(max(lo, 1e-9 * hi), hi, 200)  # 200 points: resolves every registered form
    check_positive_widths(out, V, where="V_range_mps")
    return out


def check_positive_widths(calibration, V_mps, *, where="V"):
    """Raise :class:`ParameterError` unless sigma_m, sigma_p > 0 and eps_max, mean finite.

    Checked at every speed of ``V_mps`` (m/s).

    Used by :func:`validate_calibration` on the calibrated range and by the DSMC on the
    range of speeds it will visit (extrapolation outside ``V_range_mps``).
    """
    vals = evaluate_calibration(calibration, V_mps)
    V = np.asarray(V_mps, dtype=float)
    for k in LAW_NAMES:
        bad = ~np.isfinite(vals[k])
        if k.startswith("sigma"):
            bad |= ~(vals[k] > 0)
        if np.any(bad):
            v0 = float(np.atleast_1d(V)[np.argmax(np.atleast_1d(bad))])
            x0 = float(np.atleast_1d(vals[k])[np.argmax(np.atleast_1d(bad))])
            need = "> 0" if k.startswith("sigma") else "finite"
            raise ParameterError(
                f"laws.{k}: must be {need} for every V on {where}, "
                f"but {k}({v0:.4g} m/s) = {x0:.4g}; "
                "fix the law's parameters or narrow the speed range"
            )


def extrapolation_problems(calibration, V_mps):
    """Laws that are not physical at some of the speeds ``V_mps`` (m/s).

    Returns a list of ``(law, what, V)``: the first speed at which ``sigma_m`` or
    ``sigma_p`` is not > 0 (or a law not finite), ``eps_max > 1``, the ``mean`` law > 1 or
    < -1, the ALD's own mean ``eps_max + sigma_p - sigma_m`` (Eq. (48)) > 1, or its
    ``<eps^2> = mean^2 + sigma_m^2 + sigma_p^2 > 1`` (the impact gains energy on average).
    Each law is reported once, at the failing speed nearest to ``V_range_mps``.
    """
    V = np.atleast_1d(np.asarray(V_mps, dtype=float))
    with np.errstate(all="ignore"):
        vals = evaluate_calibration(calibration, V)
        ald_mean = vals["eps_max"] + vals["sigma_p"] - vals["sigma_m"]
        ald_eps2 = ald_mean**2 + vals["sigma_m"] ** 2 + vals["sigma_p"] ** 2
    tests = [
        ("sigma_m", "sigma_m <= 0", ~(vals["sigma_m"] > 0)),
        ("sigma_p", "sigma_p <= 0", ~(vals["sigma_p"] > 0)),
        ("eps_max", "eps_max > 1", ~(vals["eps_max"] <= 1.0)),
        ("mean", "<eps> > 1", ~(vals["mean"] <= 1.0)),
        ("mean", "<eps> < -1", ~(vals["mean"] >= -1.0)),
        ("sigma_m", "the ALD's mean eps_max + sigma_p - sigma_m > 1", ~(ald_mean <= 1.0)),
        (
            "sigma_m",
            "the ALD's <eps^2> = mean^2 + sigma_m^2 + sigma_p^2 > 1 (an impact would gain "
            "energy on average)",
            ~(ald_eps2 <= 1.0),
        ),
    ]
    lo, hi = calibration["V_range_mps"]
    with np.errstate(divide="ignore"):
        # log-distance from the calibrated range: report the failing speed nearest to it
        dist = np.where(V < lo, np.log(lo / V), np.where(V > hi, np.log(V / max(hi, 1e-300)), 0.0))
    out = []
    for law, what, bad in tests:
        if bad.any() and law not in [p[0] for p in out]:
            k = int(np.flatnonzero(bad)[np.argmin(dist[bad])])
            x = {"sigma_m": vals["sigma_m"], "sigma_p": vals["sigma_p"]}.get(law)
            detail = f" ({law} = {x[k]:.3g})" if x is not None and "ALD" not in what else ""
            out.append((law, what + detail, float(V[k])))
    return out


def check_physical(calibration, V_mps, *, where="V"):
    """Refuse laws that are not physical at speeds ``V_mps`` (m/s) outside the measured range.

    Inside ``V_range_mps`` the laws are used as fitted (only :func:`check_positive_widths`
    applies); outside it (as fitted, or clamped when ``extrapolation.mode = "clamp"``)
    ``sigma_m, sigma_p > 0``, ``eps_max <= 1`` and ``<eps> <= 1`` (the mean law, and the
    ALD's Eq. (48) mean): an impact returns no more energy than it had on average. The
    error names the law, the speed and the ways out.
    """
    V = np.atleast_1d(np.asarray(V_mps, dtype=float))
    lo, hi = calibration["V_range_mps"]
    inside = (V >= lo) & (V <= hi)
    if inside.any():
        check_positive_widths(calibration, V[inside], where=where)
    if inside.all():
        return
    probs = extrapolation_problems(calibration, V[~inside])
    if probs:
        # the failure nearest to the calibrated range is the one the run meets first
        law, what, v = min(
            probs, key=lambda p: abs(math.log(p[2] / lo if p[2] < lo else p[2] / hi))
        )
        raise ParameterError(
            f"laws.{law}: {what} at V = {v:.4g} m/s, outside the calibrated range "
            f"{lo:g}..{hi:g} m/s but on {where}; the fitted law cannot be extrapolated "
            "there (clamp the laws to the range's end values, stop the run at a higher "
            "temperature, or calibrate down to lower speeds)"
        )


def load_calibration(path):
    """Read and validate a calibration JSON file.

    Parameters
    ----------
    path : str or os.PathLike
        A file in the ``bouncelab.calibration`` schema (as written by ``bouncelab fit``).

    Returns
    -------
    calibration : dict
        Validated, see :func:`validate_calibration`.

    Raises
    ------
    ParameterError
        Missing/unreadable file, invalid JSON (with line and column) or invalid content.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ParameterError(f"calibration file {str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"calibration file {str(p)!r} cannot be read: {exc}") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError(
            f"calibration file {str(p)!r} is not valid JSON "
            f"(line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    try:
        return validate_calibration(d)
    except ParameterError as exc:
        raise ParameterError(f"calibration file {str(p)!r}: {exc}") from None


def paper_calibration():
    """The seed paper's stochastic COR as a calibration (``model/data/paper_calibration.json``).

    * ``eps_max(V)``: Eq. (9), Padé [1/4], ``beta = 0.0467`` (seed paper Sec. 2.2);
    * ``mean(V) = 1 - 0.05317 V^(4/25)`` (seed paper, line after Eq. (48));
    * Eq. (48) fixes only ``sigma_m - sigma_p = eps_max - <eps>``. The paper does not
      give the second relation. **Our choice:** the upper width scales like the mean
      inelasticity, ``sigma_p(V) = 0.25 (1 - <eps>) = 0.0132925 V^(4/25)`` (a ``power`` law),
      and ``sigma_m = eps_max - <eps> + sigma_p`` (``eq48``). At ``V = 1 m/s`` this gives
      ``sigma_p = 0.0133``, ``sigma_m = 0.0144``, a standard deviation of ``eps`` of
      0.020, the order of the scatter in the paper's Fig. 2 at 1 m/s.

    Why this choice: (i) positivity. ``eps_max - <eps>`` is positive for ``V`` below about
    3 m/s, negative above (the Padé drops faster than ``V^(4/25)``), and
    ``-(eps_max - <eps>)/(1 - <eps>)`` never exceeds 0.18 for ``V <= 1e6`` m/s, so a ratio
    0.25 keeps ``sigma_m > 0`` from ``V -> 0`` (where ``sigma_m -> 0.05317 V^(4/25)``) to
    ``V = 1e6`` m/s, far beyond the speeds a DSMC at ``T0 = 1`` visits (``|g_n| < 20``).
    (ii) the asymptotic exponent is kept. ``Var eps = sigma_m^2 + sigma_p^2 = O(V^(8/25))``,
    so ``<1 - eps^2> = 1 - <eps>^2 - Var eps = 2 delta V^(4/25) (1 + O(V^(4/25)))``: the
    width changes the prefactor of the cooling rate by a relative ``O(V^(4/25))`` (0.4 % at
    1 m/s) and the exponent ``k = 2/(1 + 4/25) = 50/29`` not at all. ``dsmc.theory``
    evaluates the exact effect for the DSMC's theory curve.

    Returns
    -------
    calibration : dict
        A validated calibration (a fresh copy each call).

    References
    ----------
    Seed paper Eqs. (9), (47)–(49).
    """
    text = resources.files("model").joinpath("data/paper_calibration.json").read_text()
    return validate_calibration(json.loads(text))


def build_paper_calibration():
    """The dict stored in ``model/data/paper_calibration.json`` (see :func:`paper_calibration`)."""
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "laws": {
            "eps_max": {"form": "pade14", "params": {"beta": PAPER_BETA}, "errors": {}},
            "sigma_m": {"form": "eq48", "params": {}, "errors": {}},
            "sigma_p": {
                "form": "power",
                "params": {"a": PAPER_SIGMA_P_RATIO * PAPER_DELTA, "b": PAPER_ETA},
                "errors": {},
            },
            "mean": {
                "form": "power_mean",
                "params": {"delta": PAPER_DELTA, "eta": PAPER_ETA},
                "errors": {},
            },
        },
        "V_range_mps": [0.0, 1.4],
        "source": {
            "reference": "Gunkelmann et al., seed paper, Eqs. (9), (47)-(49)",
            "eps_max": f"Eq. (9), Pade [1/4], beta = {PAPER_BETA}",
            "mean": "<eps> = 1 - 0.05317 V^(4/25)",
            "sigma_p": "not in the paper: bouncelab's choice sigma_p = 0.25 (1 - <eps>)",
            "sigma_m": "Eq. (48): sigma_m = eps_max - <eps> + sigma_p",
        },
    }


# ----------------------------------------------------------------------------- evaluation


def law_pade14(V, beta):
    """The ``pade14`` law: Eq. (9), Padé [1/4] (:func:`model.cor.eps_pade14`).

    Positional parameters, so that the fits of :mod:`model.calibrate` use it as the model.

    Examples
    --------
    >>> float(law_pade14(0.0, 0.0467))
    1.0
    """
    return eps_pade14(V, beta=beta)


def law_power_mean(V, delta, eta):
    """The ``power_mean`` law ``1 - delta V^eta`` (the paper's ``<eps>``, Eq. (49)).

    Examples
    --------
    >>> round(float(law_power_mean(1.0, 0.05317, 0.16)), 12)
    0.94683
    """
    return 1.0 - delta * np.power(V, eta)


def law_power(V, a, b):
    """The ``power`` law ``a V^b`` (a width; ``V = 0`` with ``b < 0``, or a product beyond
    the float range, gives inf silently: :func:`validate_calibration` refuses a law that is
    not finite on its range).

    Examples
    --------
    >>> float(law_power(4.0, 0.01, 0.5))
    0.02
    """
    with np.errstate(divide="ignore", over="ignore"):
        return a * np.power(V, b)


def _law_numpy(law, V):
    form = law["form"]
    p = law["params"]
    if form == "constant":
        return np.full_like(V, p["value"])
    if form == "pade14":
        return law_pade14(V, p["beta"])
    if form == "pade36":
        return eps_pade36(V, beta=p["beta"])
    if form in ("power_mean", "power") and "delta" in p:
        return law_power_mean(V, p["delta"], p["eta"])
    if form == "power":
        return law_power(V, p["a"], p["b"])
    raise ParameterError(
        f"law form {form!r} is derived from the other laws; "
        "use evaluate_calibration(calibration, V)"
    )


def _valid_speeds(V_mps):
    try:
        V = np.asarray(V_mps, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(
            f"V_mps: must be a number or an array of numbers, got {V_mps!r}"
        ) from None
    if np.isnan(V).any() or (V < 0).any():
        raise ParameterError("V_mps: impact speeds must be >= 0 m/s and not NaN")
    return V


def evaluate(law, V_mps):
    """Value of one (non-derived) law at normal impact speeds ``V_mps``.

    Parameters
    ----------
    law : dict
        ``{"form": ..., "params": {...}}`` (validated with :func:`validate_calibration`).
    V_mps : float or array_like
        Normal impact speeds in m/s, ``>= 0``.

    Returns
    -------
    value : float or ndarray
        Same shape as ``V_mps``. For an ``eq48`` law use :func:`evaluate_calibration`.
    """
    V = _valid_speeds(V_mps)
    out = _law_numpy(_validate_law("law", law), np.atleast_1d(V)).reshape(V.shape)
    return float(out[()]) if V.ndim == 0 else out


def evaluate_calibration(calibration, V_mps):
    """All four laws at ``V_mps``, with the ``eq48`` law derived from Eq. (48).

    Returns
    -------
    values : dict of ndarray
        Keys ``eps_max``, ``sigma_m``, ``sigma_p``, ``mean`` (m/s-independent numbers),
        each of the shape of ``V_mps`` (at least 1-D).
    """
    V = np.atleast_1d(_valid_speeds(V_mps))
    if calibration.get("extrapolation", {}).get("mode") == "clamp":
        V = np.clip(V, *calibration["V_range_mps"])
    laws = calibration["laws"]
    vals = {k: _law_numpy(laws[k], V) for k in LAW_NAMES if laws[k]["form"] != "eq48"}
    if "sigma_m" not in vals:
        vals["sigma_m"] = vals["eps_max"] - vals["mean"] + vals["sigma_p"]
    elif "sigma_p" not in vals:
        vals["sigma_p"] = vals["sigma_m"] - vals["eps_max"] + vals["mean"]
    elif "mean" not in vals:
        vals["mean"] = vals["eps_max"] - vals["sigma_m"] + vals["sigma_p"]
    return {k: vals[k] for k in LAW_NAMES}


def kernel_arrays(calibration):
    """The calibration as arrays for njit code: ``(codes int64 (4,), params float64 (5, 2))``.

    Row order ``eps_max, sigma_m, sigma_p, mean``; ``params[i]`` holds the law's parameters
    in the order of its :class:`LawForm` (padded with 0); ``params[4]`` is the speed range
    ``(lo, hi)`` the speed is clamped to (``extrapolation.mode = "clamp"``), else ``(0, 0)``.
    Evaluate with :func:`ald_params`.
    """
    codes = np.zeros(4, dtype=np.int64)
    params = np.zeros((5, 2), dtype=np.float64)
    if calibration.get("extrapolation", {}).get("mode") == "clamp":
        params[4] = calibration["V_range_mps"]
    for i, k in enumerate(LAW_NAMES):
        law = calibration["laws"][k]
        lf = _form_for(k, law)
        codes[i] = lf.code
        for j, name in enumerate(lf.params):
            params[i, j] = law["params"][name]
    return codes, params


@njit(cache=True)
def _law_scalar(code, p0, p1, v, lnv):
    """One law at speed ``v`` (m/s), ``lnv = ln v``; ``code`` from :data:`FORMS` (eq48: caller).

    Power laws use ``exp(p1 lnv)`` so that one logarithm serves all laws of a collision.
    """
    if code == 0:
        return p0
    if code == 1:
        return pade14_scalar(v, p0)
    if code == 2:
        return 1.0 - p0 * (math.exp(p1 * lnv) if p1 != 0.0 else 1.0)
    if code == 3:
        return p0 * (math.exp(p1 * lnv) if p1 != 0.0 else 1.0)
    if code == 5:
        return pade36_scalar(v, p0)
    return math.nan


@njit(cache=True)
def ald_params(codes, params, v):
    """``(eps_max, sigma_m, sigma_p)`` of the calibration arrays at speed ``v`` (m/s); njit."""
    if params.shape[0] > 4 and params[4, 1] > 0.0:
        v = min(max(v, params[4, 0]), params[4, 1])
    lnv = math.log(v) if v > 0.0 else -math.inf
    e = _law_scalar(codes[0], params[0, 0], params[0, 1], v, lnv)
    if codes[1] == 4:
        sp = _law_scalar(codes[2], params[2, 0], params[2, 1], v, lnv)
        mean = _law_scalar(codes[3], params[3, 0], params[3, 1], v, lnv)
        sm = e - mean + sp
    elif codes[2] == 4:
        sm = _law_scalar(codes[1], params[1, 0], params[1, 1], v, lnv)
        mean = _law_scalar(codes[3], params[3, 0], params[3, 1], v, lnv)
        sp = sm - e + mean
    else:
        sm = _law_scalar(codes[1], params[1, 0], params[1, 1], v, lnv)
        sp = _law_scalar(codes[2], params[2, 0], params[2, 1], v, lnv)
    return e, sm, sp


# ------------------------------------------------------------------------- sampling
def sample_bouncing(calibration, *, n_sequences, rng, V0_range_mps=(1.33, 1.4), V_min_mps=0.1):
    """Paper-like (V, eps) data: bounce sequences whose eps are drawn from a calibration.

    Each sequence starts at a speed uniform in ``V0_range_mps`` (the paper's experiment:
    drops from 9-10 cm, Sec. 2.1) and bounces with ``V_{k+1} = |eps_k| V_k``, ``eps_k`` drawn
    from the ALD of Eq. (47) at ``V_k`` by inversion (Eq. (54)), until ``V < V_min_mps``:
    the speeds are spread like those of a bouncing-ball experiment (density ~ 1/V).

    Parameters
    ----------
    calibration : dict
        A validated calibration (e.g. :func:`paper_calibration`).
    n_sequences : int
        Number of drops.
    rng : numpy.random.Generator
    V0_range_mps : (float, float)
        Range of the first impact speed, m/s.
    V_min_mps : float
        A sequence ends when its speed drops below this, m/s (> 0).

    Returns
    -------
    V_mps, eps : ndarray, shape (n,)

    References
    ----------
    Seed paper Sec. 2.1, Sec. 3.3 (the same Monte Carlo of a bouncing ball), Eq. (54).
    """
    if not isinstance(rng, np.random.Generator):
        raise ParameterError("rng: a numpy.random.Generator is required")
    n = int(n_sequences)
    lo, hi = (float(v) for v in V0_range_mps)
    vmin = float(V_min_mps)
    if n < 1 or not (0 < vmin < lo <= hi):
        raise ParameterError("need n_sequences >= 1 and 0 < V_min_mps < V0_range_mps[0] <= [1]")
    V = rng.uniform(lo, hi, n)
    alive = np.ones(n, dtype=bool)
    Vs, es = [], []
    for _ in range(100_000):  # a sequence with <eps> < 1 ends; the cap guards eps >= 1 laws
        if not alive.any():
            break
        v = V[alive]
        p = evaluate_calibration(calibration, v)
        e = ald_sample(
            rng, v.size, eps_max=p["eps_max"], sigma_m=p["sigma_m"], sigma_p=p["sigma_p"]
        )
        Vs.append(v)
        es.append(e)
        v_next = v * np.abs(e)
        V[alive] = v_next
        alive[alive] = v_next >= vmin
    return np.concatenate(Vs), np.concatenate(es)
