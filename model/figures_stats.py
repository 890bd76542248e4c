"""Figures of (V, eps) statistics and of the stochastic-COR calibration.

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state); the command
line saves it with :func:`bouncelab.outputs.save_figure`.

* :func:`eps_vs_speed_figure`: eps against V with the running median and the 5 %/95 %
  quantiles (seed paper Fig. 2, top);
* :func:`bin_histograms_figure`: normalised histograms of eps per speed bin on a log scale
  with the fitted asymmetric Laplace densities (Fig. 2, bottom);
* :func:`sigma_r_figure`: sigma_r(V) of Eq. (10) (Figs. 6, 9), with the ALD standard
  deviation of each bin;
* :func:`laws_figure`: per-bin ALD parameters with bootstrap errors and the fitted laws;
* :func:`gof_figure`: a Q-Q plot per bin (fitted ALD quantiles against the data) with
  the Kolmogorov-Smirnov p-value.

References
----------
Seed paper Figs. 2, 6, 9; Eqs. (3), (9), (10), (47)-(49).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from model.calibration import evaluate_calibration
from model.laplace import ald_pdf, ald_ppf_array

DENSITY_ABOVE = 20_000  # more points than this: draw eps(V) as a 2-D histogram (log colour)


def eps_vs_speed_figure(V_mps, eps, quantiles, *, title=None):
    """eps against V with the running median and 5 %/95 % quantile lines (Fig. 2 top).

    Parameters
    ----------
    V_mps, eps : array_like, shape (n,)
        The data (m/s, dimensionless).
    quantiles : pandas.DataFrame
        Output of :func:`model.stats.running_quantiles` with columns ``q05, q50, q95``.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    V = np.asarray(V_mps, float)
    e = np.asarray(eps, float)
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    if V.size > DENSITY_ABOVE:
        from matplotlib.colors import LogNorm

        lo, hi = np.quantile(e, [0.001, 0.999])
        pad = 0.1 * (hi - lo)
        h = ax.hist2d(
            V,
            e,
            bins=[200, 200],
            range=[[V.min(), V.max()], [lo - pad, hi + pad]],
            norm=LogNorm(),
            cmap="viridis",
            cmin=1,
        )
        fig.colorbar(h[3], ax=ax, label="impacts per cell")
    else:
        ax.plot(V, e, ".", ms=2, alpha=0.4, color="0.4", label=f"{V.size} impacts")
    q = quantiles
    ax.plot(q["V_mps"], q["q50"], "-", color="tab:red", lw=1.5, label="median")
    ax.plot(q["V_mps"], q["q05"], "--", color="tab:red", lw=1, label="5 % / 95 %")
    ax.plot(q["V_mps"], q["q95"], "--", color="tab:red", lw=1)
    ax.set_xlabel("impact speed V (m/s)")
    ax.set_ylabel("coefficient of restitution ε")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(title or "ε(V) with running median and 90 % band (cf. seed paper Fig. 2)")
    fig.tight_layout()
    return fig


def _bin_selector(V, edges, b):
    last = b == edges.size - 2
    return (V >= edges[b]) & ((V <= edges[b + 1]) if last else (V < edges[b + 1]))


def bin_histograms_figure(V_mps, eps, binfits, *, max_bins=8, title=None):
    """Normalised histograms of eps per speed bin (log y) with the fitted ALD (Fig. 2 bottom).

    Parameters
    ----------
    V_mps, eps : array_like, shape (n,)
    binfits : model.stats.BinFits
        Per-bin fits (:func:`model.stats.fit_bins`).
    max_bins : int
        At most this many bins are drawn (evenly chosen among the fitted ones).

    Returns
    -------
    matplotlib.figure.Figure
    """
    V = np.asarray(V_mps, float)
    e = np.asarray(eps, float)
    t = binfits.table
    fig = Figure(figsize=(9, 4.5))
    ax = fig.add_subplot()
    if len(t) == 0:
        ax.text(0.5, 0.5, "no bin could be fitted", ha="center", transform=ax.transAxes)
        return fig
    rows = np.unique(np.linspace(0, len(t) - 1, min(max_bins, len(t))).round().astype(int))
    colors = [f"C{i % 10}" for i in range(rows.size)]
    for c, r in zip(colors, rows, strict=True):
        row = t.iloc[r]
        b = int(np.searchsorted(binfits.edges, row.V_lo, side="right") - 1)
        x = e[_bin_selector(V, binfits.edges, b)]
        lo, hi = np.quantile(x, [0.002, 0.998])
        dens, edges = np.histogram(x, bins=60, range=(lo, hi), density=True)
        dens = dens * np.mean((x >= lo) & (x <= hi))  # normalise to all points of the bin
        mid = 0.5 * (edges[1:] + edges[:-1])
        ok = dens > 0
        ax.plot(
            mid[ok],
            dens[ok],
            "o",
            ms=3,
            color=c,
            label=f"{row.V_lo:.2f}–{row.V_hi:.2f} m/s (n={int(row.n)})",
        )
        grid = np.linspace(lo, hi, 400)
        ax.plot(
            grid,
            ald_pdf(grid, eps_max=row.eps_max, sigma_m=row.sigma_m, sigma_p=row.sigma_p),
            "-",
            color=c,
            lw=1,
        )
    ax.set_yscale("log")
    ax.set_xlabel("coefficient of restitution ε")
    ax.set_ylabel("probability density")
    # beside the axes: the histograms fill the whole plot area
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title(title or "ε per speed bin and fitted asymmetric Laplace (cf. Fig. 2 bottom)")
    fig.tight_layout()
    return fig


def sigma_r_figure(sigma_r_table, *, binfits=None, dV_mps=None, title=None):
    """sigma_r(V) of Eq. (10) (cf. seed paper Figs. 6, 9), with the per-bin ALD std.

    Parameters
    ----------
    sigma_r_table : pandas.DataFrame
        Output of :func:`model.stats.sigma_r` (``V_mps``, ``sigma_r``).
    binfits : model.stats.BinFits, optional
        Adds ``sqrt(sigma_m^2 + sigma_p^2)`` of each bin's fit.
    dV_mps : float, optional
        Window half-width, for the legend.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    s = sigma_r_table
    lab = "σ_r, Eq. (10)" + (f", δV = {dV_mps:g} m/s" if dV_mps else "")
    ax.plot(s["V_mps"], s["sigma_r"], "-", color="tab:blue", lw=1.2, label=lab)
    if binfits is not None and len(binfits.table):
        t = binfits.table
        ax.plot(
            t["V_mean"],
            np.hypot(t["sigma_m"], t["sigma_p"]),
            "s",
            color="tab:red",
            label="ALD fit per bin, √(σ_m² + σ_p²)",
        )
    ax.set_xlabel("impact speed V (m/s)")
    ax.set_ylabel("standard deviation of ε")
    ax.legend(fontsize=8)
    ax.set_title(title or "scatter of ε against impact speed")
    fig.tight_layout()
    return fig


def laws_figure(binfits, calibration, *, title=None):
    """Per-bin eps_max, mean, sigma_m, sigma_p (bootstrap errors) with the fitted laws.

    Parameters
    ----------
    binfits : model.stats.BinFits
    calibration : dict
        The fitted calibration (:func:`model.calibrate.calibrate`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = binfits.table
    fig = Figure(figsize=(9, 6.5))
    axes = fig.subplots(2, 2).ravel()
    lo, hi = calibration["V_range_mps"]
    grid = np.linspace(max(lo, 1e-6), hi, 300)
    vals = evaluate_calibration(calibration, grid)
    names = {
        "eps_max": "mode ε_max",
        "mean": "mean ⟨ε⟩",
        "sigma_m": "σ_m (below mode)",
        "sigma_p": "σ_p (above mode)",
    }
    for ax, k in zip(axes, ("eps_max", "mean", "sigma_m", "sigma_p"), strict=True):
        err = t[f"{k}_se"] if f"{k}_se" in t else None
        ax.errorbar(
            t["V_mean"],
            t[k],
            yerr=err,
            fmt="o",
            ms=3,
            color="tab:blue",
            label="per bin (bootstrap se)",
        )
        law = calibration["laws"][k]
        par = ", ".join(
            f"{p}={v:.4g}±{law['errors'].get(p) or math.nan:.2g}" for p, v in law["params"].items()
        )
        ax.plot(grid, vals[k], "-", color="tab:red", label=f"{law['form']}: {par}")
        ax.set_title(names[k], fontsize=9)
        ax.set_xlabel("V (m/s)", fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle(
        title or "asymmetric-Laplace parameters and fitted laws (Eqs. (9), (47)–(49))", fontsize=10
    )
    fig.tight_layout()
    return fig


def gof_figure(V_mps, eps, binfits, *, max_bins=12, title=None):
    """Q-Q plot per speed bin: data quantiles against the fitted ALD quantiles.

    The panel title gives the Kolmogorov-Smirnov statistic and its nominal p-value and
    the fit's status (``ok`` / flags).

    Returns
    -------
    matplotlib.figure.Figure
    """
    V = np.asarray(V_mps, float)
    e = np.asarray(eps, float)
    t = binfits.table
    nb = min(max_bins, len(t))
    ncol = min(4, max(nb, 1))
    nrow = max(1, math.ceil(nb / ncol))
    fig = Figure(figsize=(2.6 * ncol, 2.4 * nrow))
    if nb == 0:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no bin could be fitted", ha="center", transform=ax.transAxes)
        return fig
    rows = np.unique(np.linspace(0, len(t) - 1, nb).round().astype(int))
    for j, r in enumerate(rows):
        ax = fig.add_subplot(nrow, ncol, j + 1)
        row = t.iloc[r]
        b = int(np.searchsorted(binfits.edges, row.V_lo, side="right") - 1)
        x = np.sort(e[_bin_selector(V, binfits.edges, b)])
        u = (np.arange(x.size) + 0.5) / x.size
        q = ald_ppf_array(u, eps_max=row.eps_max, sigma_m=row.sigma_m, sigma_p=row.sigma_p)
        ax.plot(q, x, ".", ms=2, color="tab:blue")
        lim = [min(q[0], x[0]), max(q[-1], x[-1])]
        ax.plot(lim, lim, "-", color="0.5", lw=0.8)
        flags = row["flags"] or "ok"  # (row.flags would be pandas' Series.flags)
        ax.set_title(
            f"{row['V_lo']:.2f}–{row['V_hi']:.2f} m/s [{flags}]\n"
            f"KS={row['ks_stat']:.3f}, p={row['ks_pvalue']:.2g}",
            fontsize=7,
        )
        ax.tick_params(labelsize=6)
    fig.suptitle(title or "Q-Q: data against fitted asymmetric Laplace (KS nominal p)", fontsize=9)
    fig.tight_layout()
    return fig
