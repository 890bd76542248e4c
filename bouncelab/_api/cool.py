"""``bouncelab.cool``: DSMC of a cooling granular gas beside kinetic theory."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pandas as pd

from bouncelab._api._common import check_seed
from dsmc.compare import CoolingSettings
from model.errors import ParameterError

__all__ = ["CoolingResult", "CoolingSettings", "cool"]


@dataclasses.dataclass
class CoolingResult:
    """A cooling run, its fits and kinetic theory.

    Attributes
    ----------
    curve : DataFrame
        The CSV of ``bouncelab cool``: ``tau, T, collisions_per_particle, T_theory``
        (units ``m = 1``, ``n sigma^2 = 1``, ``T0 = 1``).
    summary : dict
        The summary of ``bouncelab cool --json`` (without ``out``): fitted exponent ``k``
        and ``tau0`` beside ``k_theory``, ``tau0_theory`` and the same fits to the theory
        curve, ``fit_note``, counters, ``seed``.
    run : dsmc.cooling.CoolingRun
        The run itself.
    cor : dsmc.laws.CorModel
        Its COR law.
    """

    curve: pd.DataFrame
    summary: dict
    run: object
    cor: object

    def plot(self, *, title: str | None = None):
        """The seed paper's Fig. 12: T(tau) of the run, kinetic theory and the fit.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from dsmc import figures

        s = self.summary
        return figures.cooling_figure(
            self.run.tau,
            self.run.T,
            T_theory=self.curve["T_theory"].to_numpy(),
            T0=self.run.T0,
            k_fit=None if math.isnan(s["k"]) else s["k"],
            tau0_fit=None if math.isnan(s["tau0"]) else s["tau0"],
            label=f"DSMC, N = {self.run.n_particles}",
            title=title or self.cor.label,
        )

    def save(self, path: str | os.PathLike) -> None:
        """Write :attr:`curve` as ``bouncelab cool --out`` does (CSV, atomically)."""
        from bouncelab.outputs import write_csv

        write_csv(self.curve, path, float_format="%.10g")


def _in_api_words(check, *args, **kwargs):
    """Call ``check``; its messages name ``CoolingSettings.n_particles`` as ``particles``."""
    try:
        return check(*args, **kwargs)
    except ParameterError as exc:
        raise ParameterError(str(exc).replace("`n_particles`", "`particles`")) from None


def cool(
    cor,
    *,
    particles: int = 100_000,
    decades: float | None = None,
    until_T: float | None = None,
    until_tau: float | None = None,
    window_decades: float = 2.0,
    seed: int = 0,
    threads: int | None = None,
    kernel: str = "blocked",
    extrapolate: str = "none",
    progress=None,
) -> CoolingResult:
    """Simulate a granular gas cooling freely and compare it with kinetic theory.

    Direct simulation Monte Carlo of the homogeneous cooling state (seed paper Sec. 4.3)
    with a constant, viscoelastic (Eq. (9)) or stochastic (Eq. (47)) COR; the late-time
    law ``T0/(1 + tau/tau0)^k`` fitted over the last ``window_decades`` decades of T,
    beside the kinetic-theory curve and its exponent ``k_theory = 2/(1 + eta)``
    (:func:`dsmc.compare.compare_with_theory`). Units ``m = 1``, ``n sigma^2 = 1``,
    ``T0 = 1``; the eps laws are evaluated at the pair's normal relative speed read as
    m/s. The same numbers as ``bouncelab cool``.

    Parameters
    ----------
    cor : str or dsmc.laws.CorModel
        ``"constant:EPS"``, ``"viscoelastic[:BETA]"``, ``"stochastic[:CALIBRATION.json]"``
        (:func:`dsmc.compare.cor_law`), or a law.
    particles : int
        Number of quasi-particles N (2 .. 2e8 blocked, 5e7 serial).
    decades : float, optional
        Stop when T has fallen by this many decades (default 4).
    until_T : float, optional
        Or stop when T <= until_T (T0 = 1).
    until_tau : float, optional
        Also stop at this time (required for ``constant:1``, which does not cool).
    window_decades : float
        Decades of T at the end of the run the fits use.
    seed : int
        Seed of the initial velocities and of the kernel's random numbers.
    threads : int, optional
        Threads of the blocked kernel (default all cores); the result does not depend
        on it.
    kernel : {"blocked", "serial"}
        Cache-sized blocks in parallel in float32 (default), or one core in float64.
    extrapolate : {"none", "clamp"}
        Stochastic law outside its calibrated speed range: as fitted, refused where it
        becomes unphysical ("none"), or held at the range's end values ("clamp").
    progress : callable, optional
        ``progress(tau, T, collisions_per_particle)`` after each output time.

    Returns
    -------
    CoolingResult
        ``.curve`` (DataFrame), ``.summary`` (dict), ``.plot()``, ``.run``.

    Raises
    ------
    ParameterError
        A parameter out of range (the message names it); a law whose speeds leave its
        calibrated range.
    ResourceError
        A gas that never reaches the target temperature (give ``until_tau``).

    See Also
    --------
    bouncelab.fit : the stochastic law from (V, eps) data.
    dsmc.cooling.run_cooling : the simulation underneath.
    dsmc.compare.work_estimate : how many collisions a run needs.

    Examples
    --------
    A small gas with eps = 0.9 cooled by one decade: Haff's law, ``k = 2``.

    >>> import bouncelab
    >>> res = bouncelab.cool("constant:0.9", particles=2000, decades=1, seed=1, kernel="serial")
    >>> list(res.curve.columns)
    ['tau', 'T', 'collisions_per_particle', 'T_theory']
    >>> res.summary["k_theory"], bool(res.summary["max_rel_dev_from_theory"] < 0.1)
    (2.0, True)
    >>> bouncelab.cool("constant:0.9", particles=1)
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: `particles`: need 2..2e+08 with `kernel` blocked (memory), got 1
    """
    from dsmc import cooling
    from dsmc.compare import check_run, compare_with_theory, cooling_table, cor_law

    settings = CoolingSettings(
        n_particles=particles,
        decades=decades,
        until_T=until_T,
        until_tau=until_tau,
        window_decades=window_decades,
        kernel=kernel,
        threads=threads,
    )
    _in_api_words(settings.check)
    seed = check_seed(seed)
    law = cor_law(cor, extrapolate=extrapolate)
    _in_api_words(check_run, law, settings, spec=cor if isinstance(cor, str) else None)
    run = cooling.run_cooling(
        law,
        n_particles=particles,
        decades=decades,
        until=until_T,
        tau_max=until_tau,
        rng=np.random.default_rng(seed),
        progress=progress,
        kernel=kernel,
        threads=threads,
    )
    if run.extra.get("interrupted") and len(run.T) < 2:
        raise KeyboardInterrupt  # interrupted before the first output time: nothing to show
    summary, T_theory = compare_with_theory(run, law, window_decades=window_decades)
    summary["seed"] = seed
    return CoolingResult(cooling_table(run, T_theory), summary, run, law)
