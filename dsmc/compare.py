"""A cooling run against kinetic theory, and what a run needs, in the words of parameters.

The comparison ``bouncelab cool`` reports, reachable from Python:

* :func:`cor_law` turns a COR specification (``"constant:0.9"``, ``"viscoelastic"``,
  ``"viscoelastic:0.05"``, ``"stochastic"``, ``"stochastic:calibration.json"``) into a
  :class:`dsmc.laws.CorModel`;
* :class:`CoolingSettings` holds the run options (particles, stop, fit window, kernel)
  and checks them (:meth:`CoolingSettings.check`); :func:`work_estimate` says how many
  collisions a run needs (Maxwellian estimate) and :func:`check_run` refuses a run whose
  laws leave their calibrated range or whose gas never reaches the target temperature;
* :func:`compare_with_theory` fits the late-time cooling law ``T0/(1 + tau/tau0)^k`` to a
  :class:`dsmc.cooling.CoolingRun` over its last ``window_decades`` decades of T, beside
  the same fits to the numeric kinetic-theory curve (:mod:`dsmc.theory`), and returns the
  summary and the theory curve; :func:`cooling_table` is the curve as a table.

Messages name the parameters in backticks, as Python writes them; the command-line tool
shows them as its flags (:func:`bouncelab.messages.flag_words`).
Units: ``m = 1``, ``n sigma^2 = 1``, ``T0 = 1``.

References
----------
Seed paper Sec. 4 (Eqs. (29), (35), (52)-(56)); Haff 1983; Brilliantov & Pöschel 2004.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from model.constants import PAPER_BETA
from model.errors import FitError, ParameterError, ResourceError

__all__ = [
    "CoolingSettings",
    "check_run",
    "compare_with_theory",
    "cooling_table",
    "cor_law",
    "work_estimate",
]

DECADES_DEFAULT = 4.0  # a run without a stop cools by four decades of T (the paper's Fig. 12)
MAX_WINDOW_DECADES = 30.0  # a fit window of more decades than any run reaches is a mistake


def cor_law(spec, *, extrapolate: str = "none"):
    """The COR law of a specification.

    Parameters
    ----------
    spec : str or dsmc.laws.CorModel
        ``"constant:EPS"`` (-1 < EPS <= 1), ``"viscoelastic"`` or ``"viscoelastic:BETA"``
        (BETA in s^(1/5) m^(-1/5), default 0.0467, Eq. (9)), ``"stochastic"`` (the seed
        paper's calibration, Eq. (47)) or ``"stochastic:FILE"`` (a calibration JSON of
        :func:`bouncelab.fit`); a CorModel is returned as is.
    extrapolate : {"none", "clamp"}
        Stochastic law outside its calibrated speed range: used as fitted ("none") or
        held at the value at the nearer end of the range ("clamp").

    Returns
    -------
    dsmc.laws.CorModel

    Raises
    ------
    ParameterError
        An unknown law, a value that is not a number or out of range (message naming
        ``cor``); a calibration file that is missing or not valid.

    Examples
    --------
    >>> cor_law("constant:0.9").label
    'constant eps = 0.9'
    >>> cor_law("viscoelastic:2")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: `cor` viscoelastic:2: beta must be in [0, 1] ...
    """
    from dsmc import laws
    from model.calibration import load_calibration, paper_calibration

    if isinstance(spec, laws.CorModel):
        return spec
    if extrapolate not in ("none", "clamp"):
        raise ParameterError(f"`extrapolate`: 'none' or 'clamp', got {extrapolate!r}")
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError("`cor`: give constant:EPS, viscoelastic[:BETA] or stochastic[:FILE]")
    kind, _, arg = spec.strip().partition(":")
    kind = kind.lower()
    if kind == "constant":
        if not arg:
            raise ParameterError("`cor` constant needs a value, e.g. constant:0.9")
        try:
            eps = float(arg)
        except ValueError:
            raise ParameterError(f"`cor` constant:{arg}: {arg!r} is not a number") from None
        if not math.isfinite(eps):
            raise ParameterError(f"`cor` constant:{arg}: must be finite")
        return laws.constant(eps)
    if kind == "viscoelastic":
        if not arg:
            return laws.viscoelastic()
        try:
            beta = float(arg)
        except ValueError:
            raise ParameterError(f"`cor` viscoelastic:{arg}: {arg!r} is not a number") from None
        if not (math.isfinite(beta) and 0 <= beta <= 1):
            raise ParameterError(
                f"`cor` viscoelastic:{arg}: beta must be in [0, 1] s^(1/5) m^(-1/5) "
                f"(a steel ball has {PAPER_BETA})"
            )
        return laws.viscoelastic(beta)
    if kind == "stochastic":
        calib = paper_calibration() if not arg else load_calibration(arg)
        if arg:
            calib["source"].setdefault("file", arg)
        if extrapolate == "clamp":
            calib["extrapolation"]["mode"] = "clamp"
        return laws.stochastic(calib)
    raise ParameterError(
        f"`cor`: unknown law {kind!r}; use constant:EPS, viscoelastic[:BETA] or stochastic[:FILE]"
    )


@dataclasses.dataclass(frozen=True)
class CoolingSettings:
    """Options of a cooling run (units ``m = 1``, ``n sigma^2 = 1``, ``T0 = 1``).

    Attributes
    ----------
    n_particles : int
        Quasi-particles N (the paper: 1e5).
    decades : float, optional
        Stop when T has fallen by this many decades (default 4 when ``until_T`` is None).
    until_T : float, optional
        Or stop when ``T <= until_T`` (in [1e-100, 1)).
    until_tau : float, optional
        Also stop at this time (1/(n sigma^2 sqrt(T0/m))); needed for ``eps = 1``.
    window_decades : float
        Fit the late-time exponent over the last this many decades of T.
    kernel : {"blocked", "serial"}
        Cache-sized blocks in parallel in float32, or the one-core float64 kernel.
    threads : int, optional
        Threads of the blocked kernel (default all cores); results do not depend on it.

    Examples
    --------
    >>> CoolingSettings(n_particles=1000, decades=2).T_stop
    0.01
    >>> CoolingSettings(n_particles=1).check()
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: `n_particles`: need 2..2e+08 with `kernel` blocked (memory), got 1
    """

    n_particles: int = 100_000
    decades: float | None = None
    until_T: float | None = None
    until_tau: float | None = None
    window_decades: float = 2.0
    kernel: str = "blocked"
    threads: int | None = None

    @property
    def T_stop(self) -> float:
        """The target temperature (T0 = 1)."""
        if self.until_T is not None:
            return self.until_T
        return 10.0 ** -(DECADES_DEFAULT if self.decades is None else self.decades)

    def check_stop(self) -> None:
        """Refuse a stop (``decades``, ``until_T``, ``until_tau``) out of range."""
        from dsmc import cooling

        top = cooling.MAX_DECADES
        if self.decades is not None and self.until_T is not None:
            raise ParameterError("give `decades` or `until_T`, not both")
        if self.decades is not None and not (0 < self.decades <= top):
            raise ParameterError(f"`decades`: must be in (0, {top}], got {self.decades:g}")
        if self.until_T is not None and not (10.0**-top <= self.until_T < 1):
            raise ParameterError(
                f"`until_T`: must be a temperature in [1e-{top}, 1) (T0 = 1), got {self.until_T:g}"
            )
        if self.until_tau is not None and not (
            math.isfinite(self.until_tau) and self.until_tau > 0
        ):
            raise ParameterError(f"`until_tau`: must be > 0, got {self.until_tau:g}")

    def check(self) -> None:
        """Refuse options out of range (:meth:`check_stop` first), naming the parameter.

        Raises
        ------
        ParameterError
        """
        from dsmc import blocked, cooling

        self.check_stop()
        w = self.window_decades
        if not (math.isfinite(w) and 0 < w <= MAX_WINDOW_DECADES):
            raise ParameterError(
                f"`window_decades`: must be > 0 decades (at most {MAX_WINDOW_DECADES:g}), got {w:g}"
            )
        if self.kernel not in cooling.MAX_PARTICLES:
            raise ParameterError(
                f"`kernel`: one of {sorted(cooling.MAX_PARTICLES)}, got {self.kernel!r}"
            )
        n_max = cooling.MAX_PARTICLES[self.kernel]
        if not 2 <= self.n_particles <= n_max:
            raise ParameterError(
                f"`n_particles`: need 2..{n_max:.0e} with `kernel` {self.kernel} "
                f"(memory), got {self.n_particles}"
            )
        n_cores = blocked.max_threads()
        if self.threads is not None and not (1 <= self.threads <= n_cores):
            raise ParameterError(f"`threads`: must be in 1..{n_cores}, got {self.threads}")


def work_estimate(cor, settings: CoolingSettings) -> tuple[float, float]:
    """``(collisions per particle, total collisions)`` a run needs (Maxwellian estimate).

    Parameters
    ----------
    cor : dsmc.laws.CorModel
    settings : CoolingSettings

    Returns
    -------
    per_particle, total : float
        ``inf`` when the gas never reaches the target (and no ``until_tau`` bounds it).

    Examples
    --------
    >>> cpp, total = work_estimate(cor_law("constant:0.9"), CoolingSettings(n_particles=1000))
    >>> total == 0.5 * cpp * 1000
    True
    """
    from dsmc import cooling

    cpp = cooling.collisions_needed(cor, T0=1.0, T_stop=settings.T_stop)
    if settings.until_tau is not None and not math.isfinite(cpp):
        # bounded by time: collision rate of the initial gas 4 sqrt(pi) n sigma^2 sqrt(T0/m)
        cpp = 4.0 * math.sqrt(math.pi) * settings.until_tau
    return cpp, 0.5 * cpp * settings.n_particles


def check_run(cor, settings: CoolingSettings, *, spec=None) -> tuple[float, float]:
    """Refuse a run that cannot give a result; returns :func:`work_estimate`.

    Parameters
    ----------
    cor : dsmc.laws.CorModel
    settings : CoolingSettings
    spec : str, optional
        The specification the law came from, for messages (default its label).

    Raises
    ------
    ParameterError
        The typical speeds of the run leave the stochastic law's calibrated range where
        its laws become unphysical (:func:`dsmc.cooling.check_speed_range`).
    ResourceError
        The gas does not cool down to the target (``<1 - eps^2> <= 0`` on the way) and
        no ``until_tau`` bounds the run.
    """
    from dsmc import cooling

    try:
        cooling.check_speed_range(cor, 1.0, settings.T_stop, 1.0)
    except ParameterError as exc:
        raise ParameterError(
            f"`cor` {cor.label if spec is None else spec}: {exc} [options: "
            f"`extrapolate` clamp, or `decades`/`until_T`]"
        ) from None
    cpp, total = work_estimate(cor, settings)
    if not math.isfinite(total):
        raise ResourceError(
            f"{cor.label}: the gas does not cool down to the target temperature (<1 - eps^2> "
            f"<= 0 on the way); give `until_tau` to bound the run"
        )
    return cpp, total


def cooling_table(run, T_theory) -> pd.DataFrame:
    """The cooling curve: columns ``tau, T, collisions_per_particle, T_theory``."""
    return pd.DataFrame(
        {
            "tau": run.tau,
            "T": run.T,
            "collisions_per_particle": run.collisions_per_particle,
            "T_theory": T_theory,
        }
    )


def compare_with_theory(run, cor, *, window_decades: float = 2.0) -> tuple[dict, np.ndarray]:
    """Fits of a cooling run and of kinetic theory over the same window.

    ``k`` (with ``tau0``) is fitted as ``T0/(1 + tau/tau0)^k`` over the last
    ``window_decades`` decades of T, ``T0`` fixed; ``tau0_fixed_k`` is the same fit with
    ``k = k_theory`` (the prefactor). ``k_theory`` is the asymptotic exponent
    ``2/(1 + eta)`` (``k_theory_err`` propagated from the calibration's error of eta),
    ``tau0_theory`` the leading-order time scale; ``k_theory_window``,
    ``tau0_theory_window`` and ``tau0_fixed_k_theory_window`` are the same fits applied
    to the numeric kinetic-theory curve over the same window (like for like).

    Parameters
    ----------
    run : dsmc.cooling.CoolingRun
        The run (:func:`dsmc.cooling.run_cooling`).
    cor : dsmc.laws.CorModel
        Its COR law.
    window_decades : float
        Decades of T at the end of the run that the fits use.

    Returns
    -------
    summary : dict
        The fits above, ``fit_note`` (what was fitted and every caveat), the run's
        counters (``T_final``, ``decades_reached``, ``accepted``, ``run_time_s``, ...) and
        ``max_rel_dev_from_theory`` (max over the curve of ``|T/T_theory - 1|``).
    T_theory : ndarray, shape (n,)
        Kinetic theory at the run's times (NaN where it has none).

    References
    ----------
    Seed paper Eqs. (29), (35) and Sec. 4.3; Haff 1983; Brilliantov & Pöschel 2004.
    """
    from dsmc import cooling, theory

    window = window_decades
    run_ = run

    T0 = run_.T0
    out = {"cor": cor.label, "n_particles": run_.n_particles}
    notes = []
    try:
        T_th = theory.theory_temperature(run_.tau, cor, T0=T0, n_sigma2=run_.n_sigma2, m=run_.m)
    except ParameterError as exc:
        T_th = np.full_like(run_.T, np.nan)
        notes.append(f"no theory curve: {exc}")
    cools = not (cor.kind == "constant" and abs(cor.eps) == 1.0)
    k_th = tau0_th = k_ald = math.nan
    if not cools:
        k_th, tau0_th, k_ald = 0.0, math.inf, 0.0
    else:
        try:
            k_th = theory.exponent_theory(cor)
            tau0_th = theory.tau0_theory(cor, T0=T0, n_sigma2=run_.n_sigma2, m=run_.m)
        except ParameterError as exc:
            notes.append(str(exc))
        try:
            k_ald = theory.exponent_theory(cor, from_ald=True)
        except ParameterError as exc:
            notes.append(str(exc))
    out["k_theory"] = k_th
    # propagated from the calibration's standard error of eta (mean law), if it has one
    out["k_theory_err"] = 0.0
    # the calibration's laws held at the range's end values (--extrapolate clamp)?
    clamped = (
        cor.kind == "stochastic" and cor.calibration.get("extrapolation", {}).get("mode") == "clamp"
    )
    if cor.kind == "stochastic":
        mean = cor.calibration["laws"]["mean"]
        e_eta = mean.get("errors", {}).get("eta")
        if "eta" in mean["params"] and e_eta is not None and not clamped:
            out["k_theory_err"] = 2.0 * e_eta / (1.0 + mean["params"]["eta"]) ** 2
    out["k_theory_ald"] = k_ald  # asymptotic limit of the sampled ALD (may differ, see laws)
    out["tau0_theory"] = tau0_th
    keys = (
        "k",
        "k_err",
        "tau0",
        "tau0_err",
        "tau0_fixed_k",
        "tau0_fixed_k_err",
        "k_theory_window",
        "tau0_theory_window",
        "tau0_fixed_k_theory_window",
    )
    out.update(dict.fromkeys(keys, math.nan))
    out["fit_window_T"] = None
    out["fit_note"] = ""
    if cools:
        try:
            f = cooling.fit_cooling(run_.tau, run_.T, T0=T0, window_decades=window)
            out.update(
                k=f["k"],
                k_err=f["k_err"],
                tau0=f["tau0"],
                tau0_err=f["tau0_err"],
                fit_window_T=f["T_window"],
            )
            out["fit_note"] = (
                f"T0/(1+tau/tau0)^k fitted over the last {window:g} decades of T "
                f"({f['n_points']} points), T0 fixed"
            )
            if math.isfinite(k_th) and np.all(np.isfinite(T_th)):  # else: notes say why
                fk = cooling.fit_cooling(run_.tau, run_.T, T0=T0, window_decades=window, k=k_th)
                ft = cooling.fit_cooling(run_.tau, T_th, T0=T0, window_decades=window)
                ftk = cooling.fit_cooling(run_.tau, T_th, T0=T0, window_decades=window, k=k_th)
                out.update(
                    tau0_fixed_k=fk["tau0"],
                    tau0_fixed_k_err=fk["tau0_err"],
                    k_theory_window=ft["k"],
                    tau0_theory_window=ft["tau0"],
                    tau0_fixed_k_theory_window=ftk["tau0"],
                )
                if abs(ft["k"] - k_th) > 0.02:
                    notes.append(
                        f"the theory curve's exponent over this window ({ft['k']:.4f}) is "
                        f"not yet the asymptotic {k_th:.4f}: compare k with k_theory_window"
                    )
        except FitError as exc:
            notes.append(str(exc))
    if cor.kind == "stochastic":
        # typical normal relative speed <|g_n|> = sqrt(2/pi) v_T = sqrt(4T/(pi m)), start and end
        g_hi = math.sqrt(4.0 * T0 / (math.pi * run_.m))
        g_lo = math.sqrt(4.0 * float(run_.T[-1]) / (math.pi * run_.m))
        lo, hi = cor.calibration["V_range_mps"]
        out["typical_gn_range"] = [g_lo, g_hi]
        if g_lo < lo or g_hi > hi:
            how = (
                "clamped to the range's end values (`extrapolate` clamp)"
                if clamped
                else "extrapolated"
            )
            notes.append(
                f"typical normal speeds {g_lo:.3g}..{g_hi:.3g} leave the calibrated range "
                f"V = {lo:g}..{hi:g} m/s: the laws are {how}"
            )
    if notes:  # each reason once (the exponent and its ALD limit can fail for the same one)
        out["fit_note"] = "; ".join([out["fit_note"], *dict.fromkeys(notes)]).strip("; ")
    out.update(
        T_final=float(run_.T[-1]),
        tau_final=float(run_.tau[-1]),
        decades_reached=float(math.log10(T0 / run_.T[-1])) if run_.T[-1] > 0 else math.inf,
        reached_target=bool(run_.reached_target),
        capped=bool(run_.extra.get("capped")),
        collisions_per_particle=float(run_.collisions_per_particle[-1]),
        accepted=run_.accepted,
        candidates=run_.candidates,
        accepted_per_s=run_.accepted_per_s,
        candidates_per_s=run_.candidates_per_s,
        accepted_per_cpu_s=run_.accepted_per_cpu_s,
        cpu_time_s=run_.cpu_time_s,
        bound_violations=run_.bound_violations,
        bound_violation_fraction=run_.violation_fraction,
        gmax_factor_final=run_.gmax_factor_final,
        run_time_s=run_.run_time_s,
        kernel=run_.extra.get("kernel", "serial"),
        threads=run_.extra.get("threads", 1),
        max_rel_dev_from_theory=float(np.max(np.abs(run_.T / T_th - 1.0))),
    )
    return out, T_th
