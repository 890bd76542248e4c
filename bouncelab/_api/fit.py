"""``bouncelab.fit``: the stochastic COR of a ball from (V, eps) data."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from bouncelab._api._common import check_seed
from model.errors import FitError, ParameterError

__all__ = ["FitResult", "check_fit_options", "fit", "read_tables"]

BENIGN_FLAGS = frozenset({"eps>1"})  # analyse's informational flags: the row is a good measurement
MIN_BOOT = 20  # fewer bootstrap resamples give no usable error of a bin's parameters
MAX_BOOT = 1_000_000  # more do not sharpen an error
MIN_SAMPLES = 5  # an asymmetric Laplace fit of fewer points is meaningless
MAX_BINS = 10_000
#: the figures of ``bouncelab fit --plot DIR`` (:meth:`FitResult.figures`)
PLOT_NAMES = ("eps_vs_V.png", "histograms.png", "sigma_r.png", "laws.png", "gof.png")


def check_fit_options(*, dV_mps, n_boot, min_samples, bins=12) -> None:
    """Refuse fit options out of range, naming the parameter.

    Raises
    ------
    ParameterError
    """
    if not (isinstance(dV_mps, (int, float, np.number)) and math.isfinite(dV_mps) and dV_mps > 0):
        raise ParameterError(f"`dV_mps`: must be > 0 (m/s), got {dV_mps}")
    if n_boot < MIN_BOOT:
        raise ParameterError(
            f"`n_boot`: need >= {MIN_BOOT} resamples for usable errors, got {n_boot}"
        )
    if n_boot > MAX_BOOT:
        raise ParameterError(
            f"`n_boot`: at most 1e6 resamples (more do not sharpen an error), got {n_boot}"
        )
    if min_samples < MIN_SAMPLES:
        raise ParameterError(f"`min_samples`: must be >= {MIN_SAMPLES}, got {min_samples}")
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        if not 1 <= bins <= MAX_BINS:
            raise ParameterError(f"`bins`: the number of bins must be in 1..{MAX_BINS}, got {bins}")
        return
    edges = np.asarray(bins, dtype=float) if not isinstance(bins, str) else np.zeros(0)
    if edges.ndim != 1 or edges.size < 2 or not np.all(np.isfinite(edges)):
        raise ParameterError(
            f"`bins`: need a count or at least two finite, increasing edges in m/s, got {bins!r}"
        )
    if np.any(np.diff(edges) <= 0):
        raise ParameterError(f"`bins`: edges must be increasing speeds in m/s, got {bins!r}")


def _read_csv(p):
    try:
        return pd.read_csv(p, comment="#")
    except pd.errors.EmptyDataError:
        raise ParameterError(f"{p}: empty file (need a header with V_mps, eps)") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as exc:
        raise ParameterError(f"{p}: not a readable CSV table ({exc})") from None


def _table(item, k: int) -> tuple[pd.DataFrame, str]:
    if isinstance(item, pd.DataFrame):
        return item, f"table {k}"
    if not isinstance(item, (str, os.PathLike)):
        raise ParameterError(
            f"data: give tables (DataFrame) or CSV/parquet paths, got {type(item).__name__}"
        )
    p = Path(item)
    if not p.is_file():
        raise ParameterError(f"{p}: no such file")
    if p.suffix.lower() == ".parquet":  # impacts.parquet of `analyse` on an archive
        from bouncelab.archive import read_impacts

        return read_impacts(p), str(p)
    return _read_csv(p), str(p)


def read_tables(data, *, keep_flagged: bool = False):
    """Read and clean (V, eps) tables; returns ``(V_mps, eps, report)``.

    Rows dropped: those whose ``flag`` names a measurement problem (anything but the
    informational ``eps>1``; ``keep_flagged`` keeps them), those whose V or eps is NaN or
    empty (the last impact of a drop has no eps) and those with V <= 0.

    Parameters
    ----------
    data : path, DataFrame, or a sequence of them
        Tables with columns ``V_mps`` and ``eps`` (CSV of ``bouncelab analyse`` or
        ``simulate``, an archive's ``impacts.parquet``, :attr:`AnalysisResult.impacts`).
    keep_flagged : bool
        Keep the flagged rows.

    Returns
    -------
    V_mps, eps : ndarray, shape (n,)
    report : list of dict
        Per table: ``path, rows, flagged, nan, nonpositive_V, used``.

    Raises
    ------
    ParameterError
        An unreadable file or missing columns.
    FitError
        No usable row left.
    """
    if isinstance(data, (str, os.PathLike, pd.DataFrame)):
        items = [data]
    elif isinstance(data, (list, tuple)):
        items = list(data)
    else:
        raise ParameterError(
            "data: give a table (DataFrame), a CSV/parquet path or a list of them, got "
            f"{type(data).__name__}"
        )
    Vs, es, report = [], [], []
    for k, item in enumerate(items):
        df, where = _table(item, k)
        missing = [c for c in ("V_mps", "eps") if c not in df.columns]
        if missing:
            raise ParameterError(
                f"{where}: missing column(s) {missing}; found {list(df.columns)} "
                "(need V_mps and eps, as written by analyse or simulate)"
            )
        rows = len(df)
        flagged = np.zeros(rows, dtype=bool)
        if "flag" in df.columns and not keep_flagged:
            flags = df["flag"].fillna("").astype(str)
            flagged = np.array(
                [bool({f for f in s.split(";") if f.strip()} - BENIGN_FLAGS) for s in flags],
                dtype=bool,
            )
        V = pd.to_numeric(df["V_mps"], errors="coerce").to_numpy(float)
        e = pd.to_numeric(df["eps"], errors="coerce").to_numpy(float)
        nan = ~(np.isfinite(V) & np.isfinite(e)) & ~flagged
        nonpos = ~flagged & ~nan & ~(V > 0)
        use = ~(flagged | nan | nonpos)
        report.append(
            {
                "path": where,
                "rows": rows,
                "flagged": int(flagged.sum()),
                "nan": int(nan.sum()),
                "nonpositive_V": int(nonpos.sum()),
                "used": int(use.sum()),
            }
        )
        Vs.append(V[use])
        es.append(e[use])
    V = np.concatenate(Vs) if Vs else np.empty(0)
    e = np.concatenate(es) if es else np.empty(0)
    if V.size == 0:
        tot = {k: sum(r[k] for r in report) for k in ("rows", "flagged", "nan")}
        hint = " (use `keep_flagged` to keep flagged rows)" if tot["flagged"] else ""
        raise FitError(
            f"no usable (V, eps) rows: {tot['rows']} rows, {tot['flagged']} flagged, "
            f"{tot['nan']} NaN{hint}"
        )
    return V, e, report


@dataclasses.dataclass
class FitResult:
    """The stochastic COR of a ball: per-bin asymmetric Laplace fits and smooth laws.

    Attributes
    ----------
    calibration : dict
        The calibration (JSON of ``bouncelab fit --out``, schema of
        :mod:`model.calibration`): ``laws`` (``eps_max``: Padé Eq. (9) in beta,
        ``mean``: ``1 - delta V^eta``, ``sigma_m``, ``sigma_p``: ``a V^b``, each with
        ``params`` and ``errors``), ``V_range_mps``, ``source`` (bins, data, fits);
        ``bouncelab.cool("stochastic:FILE")`` reads it.
    bins : model.stats.BinFits
        The fit of each speed bin; ``bins.table`` is ``bouncelab fit --table``.
    V_mps, eps : ndarray, shape (n,)
        The (V, eps) pairs used.
    dV_mps : float
        Half-width of the running windows of the figures, m/s.
    """

    calibration: dict
    bins: object
    V_mps: np.ndarray
    eps: np.ndarray
    dV_mps: float = 0.01

    @property
    def laws(self) -> dict:
        """``{law: {param: value}}`` of the calibration (eps_max, mean, sigma_m, sigma_p)."""
        return {k: dict(v["params"]) for k, v in self.calibration["laws"].items()}

    def figures(self) -> dict:
        """The figures of ``bouncelab fit --plot DIR`` by file name (:data:`PLOT_NAMES`)."""
        from model import figures_stats as fs
        from model.stats import running_quantiles, sigma_r

        V, e, b = self.V_mps, self.eps, self.bins
        q = running_quantiles(V, e, dV_mps=self.dV_mps)
        s = sigma_r(V, e, dV_mps=self.dV_mps)
        return {
            "eps_vs_V.png": fs.eps_vs_speed_figure(V, e, q),
            "histograms.png": fs.bin_histograms_figure(V, e, b),
            "sigma_r.png": fs.sigma_r_figure(s, binfits=b, dV_mps=self.dV_mps),
            "laws.png": fs.laws_figure(b, self.calibration),
            "gof.png": fs.gof_figure(V, e, b),
        }

    def plot(self):
        """The eps histogram of each speed bin beside its asymmetric Laplace fit.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from model import figures_stats as fs

        return fs.bin_histograms_figure(self.V_mps, self.eps, self.bins)

    def save(self, path: str | os.PathLike) -> None:
        """Write :attr:`calibration` as ``bouncelab fit --out`` does (JSON, atomically)."""
        from bouncelab.outputs import write_json

        write_json(self.calibration, path)


def fit(
    data,
    *,
    bins=12,
    dV_mps: float = 0.01,
    n_boot: int = 200,
    min_samples: int = 20,
    seed: int = 0,
    keep_flagged: bool = False,
) -> FitResult:
    """Fit the stochastic COR: an asymmetric Laplace distribution of eps per speed bin
    and smooth laws over V.

    Per bin the maximum-likelihood asymmetric Laplace distribution (mode ``eps_max``,
    widths ``sigma_m`` below and ``sigma_p`` above, seed paper Eq. (47)) with bootstrap
    errors (:func:`model.stats.fit_bins`); over V the laws ``eps_max(V)`` (Padé Eq. (9)),
    ``<eps>(V) = 1 - delta V^eta`` and ``sigma_m,p(V) = a V^b``
    (:func:`model.calibrate.calibration_from_bins`). The same numbers as
    ``bouncelab fit``.

    Parameters
    ----------
    data : path, DataFrame, or a sequence of them
        Tables with columns ``V_mps`` (m/s) and ``eps`` (optional ``flag``), see
        :func:`read_tables`.
    bins : int or array_like of float
        Number of equal-width speed bins, or the bin edges in m/s (increasing).
    dV_mps : float
        Half-width of the Eq. (10) / running-quantile window, m/s.
    n_boot : int
        Bootstrap resamples per bin (>= 20).
    min_samples : int
        Bins with fewer points are fitted and reported but not used for the laws (>= 5).
    seed : int
        Seed of the bootstrap.
    keep_flagged : bool
        Keep rows whose ``flag`` names a measurement problem.

    Returns
    -------
    FitResult
        ``.calibration`` (dict), ``.laws``, ``.bins`` (per-bin fits), ``.plot()``,
        ``.save(path)``.

    Raises
    ------
    ParameterError
        An option out of range (the message names it), an unreadable table.
    FitError
        No usable rows, or too few for the laws.

    See Also
    --------
    bouncelab.analyse : (V, eps) from a recording.
    bouncelab.cool : a cooling gas with the fitted law (``"stochastic:FILE"``).

    Examples
    --------
    Asymmetric Laplace draws at four speeds, the mode falling with V:

    >>> import numpy as np, pandas as pd
    >>> import bouncelab
    >>> from scipy.stats import laplace_asymmetric
    >>> from model.laplace import scipy_params
    >>> rng = np.random.default_rng(0)
    >>> V = np.repeat([0.3, 0.5, 0.7, 0.9], 100)
    >>> kappa, _, scale = scipy_params(eps_max=0.9, sigma_m=0.02, sigma_p=0.01)
    >>> eps = laplace_asymmetric.rvs(kappa, 0.95 - 0.05 * V, scale, random_state=rng)
    >>> res = bouncelab.fit(pd.DataFrame({"V_mps": V, "eps": eps}), bins=4, n_boot=20)
    >>> sorted(res.laws)
    ['eps_max', 'mean', 'sigma_m', 'sigma_p']
    >>> len(res.bins.table)
    4
    >>> bouncelab.fit(pd.DataFrame({"V_mps": V, "eps": eps}), n_boot=3)
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: `n_boot`: need >= 20 resamples for usable errors, got 3
    """
    check_fit_options(dV_mps=dV_mps, n_boot=n_boot, min_samples=min_samples, bins=bins)
    seed = check_seed(seed)
    V, e, report = read_tables(data, keep_flagged=keep_flagged)
    return fit_pairs(
        V,
        e,
        report=report,
        bins=bins,
        dV_mps=dV_mps,
        n_boot=n_boot,
        min_samples=min_samples,
        seed=seed,
        keep_flagged=keep_flagged,
    )


def fit_pairs(V, e, *, report, bins, dV_mps, n_boot, min_samples, seed, keep_flagged):
    """The fits of :func:`fit` on cleaned pairs (``report`` of :func:`read_tables`)."""
    from model.calibrate import calibration_from_bins
    from model.stats import fit_bins

    rng = np.random.default_rng(seed)
    source = {
        "files": report,
        "seed": seed,
        "keep_flagged": bool(keep_flagged),
        "command": "bouncelab fit",
    }
    binfits = fit_bins(V, e, bins=bins, n_boot=n_boot, rng=rng, min_samples=min_samples)
    cal = calibration_from_bins(
        binfits, V, e, dV=dV_mps, n_boot=n_boot, min_samples=min_samples, source=source
    )
    return FitResult(cal, binfits, V, e, dV_mps)
