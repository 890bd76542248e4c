"""Figures of simulated particles (seed paper Figs. 5, 6, 8, 9, 11).

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state); the
command line saves it with :func:`bouncelab.outputs.save_figure`. The input ``df`` is
an impact table with at least the columns ``V_mps`` and ``eps`` (``simulate_scene``,
``monte_carlo_sec33``).

* :func:`fig5_eps_vs_V`: eps against V, coloured by the normalised frequency of
  occurrence (a 2-D histogram normalised per speed column), Fig. 5 (Fig. 8 for dumbbells);
* :func:`fig6_sigma_r`: sigma_r(V) of Eq. (10), Fig. 6 (Fig. 9);
* :func:`fig11_eps_histograms`: histograms of eps in speed windows with the analytic
  p_eps of Eqs. (28)–(32) (log y), Fig. 11.

The figures show whatever impact table they are given; the contact law is the one of
the simulation (``[ball] contact``, default "paper" = the seed's Eqs. (6)–(8)); the
analytic curves of Fig. 11 use ``contact`` (default "paper", as the seed).

References
----------
Seed paper Figs. 5, 6, 11; Eqs. (10), (28)–(32).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from model.cor import BETA_DEFAULT
from model.distribution import eps_pdf
from model.figures_stats import sigma_r_figure
from model.stats import sigma_r

DV_FIG6_MPS = 0.01  # seed paper: delta V = 0.01 m/s in Eq. (10)
MAX_CURVE_STATES = 200  # (V, Omega_x) states averaged for one analytic curve


def _v_eps(df):
    V = np.asarray(df["V_mps"], dtype=float)
    e = np.asarray(df["eps"], dtype=float)
    ok = np.isfinite(V) & np.isfinite(e)
    return V[ok], e[ok]


def fig5_eps_vs_V(df, *, bins=(120, 120), title=None):
    """eps against impact speed coloured by normalised frequency (seed paper Fig. 5).

    Parameters
    ----------
    df : pandas.DataFrame
        Impact table with ``V_mps`` and ``eps``.
    bins : (int, int)
        Number of bins in V and in eps.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Colour = counts / (largest count in the same V column), so that every speed is
        visible although low speeds are more frequent.
    """
    V, e = _v_eps(df)
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    if V.size == 0:
        ax.text(0.5, 0.5, "no impacts", ha="center", transform=ax.transAxes)
        return fig
    lo, hi = np.quantile(e, [0.0005, 0.9995])
    pad = 0.05 * (hi - lo) + 1e-6
    H, xe, ye = np.histogram2d(
        V, e, bins=bins, range=[[V.min(), V.max() + 1e-12], [lo - pad, hi + pad]]
    )
    col = H.max(axis=1, keepdims=True)
    Hn = np.divide(H, col, out=np.zeros_like(H), where=col > 0)
    Hn = np.ma.masked_where(H == 0, Hn)
    m = ax.pcolormesh(xe, ye, Hn.T, cmap="viridis", vmin=0, vmax=1, shading="flat")
    fig.colorbar(m, ax=ax, label="normalised frequency (per V column)")
    ax.set_xlabel("impact speed V (m/s)")
    ax.set_ylabel("coefficient of restitution ε")
    ax.set_title(title or f"ε against V, {V.size} impacts (cf. Fig. 5)")
    fig.tight_layout()
    return fig


def fig6_sigma_r(df, *, dV_mps=DV_FIG6_MPS, title=None):
    """sigma_r(V) of Eq. (10) with window half-width dV (seed paper Fig. 6).

    Uses :func:`model.stats.sigma_r` and :func:`model.figures_stats.sigma_r_figure`;
    window centres every dV from the smallest to the largest speed.
    """
    V, e = _v_eps(df)
    if V.size < 2:
        fig = Figure(figsize=(6, 4))
        fig.add_subplot().text(0.5, 0.5, "too few impacts", ha="center")
        return fig
    table = sigma_r(V, e, dV_mps=dV_mps)
    return sigma_r_figure(
        table, dV_mps=dV_mps, title=title or "σ_r(V) of the simulated particle (cf. Fig. 6)"
    )


def fig11_eps_histograms(
    df,
    *,
    V_centres_mps=(0.2, 0.4, 0.6, 0.8, 1.0),
    dV_mps=0.02,
    lam_per_m2,
    radius_m,
    asperity_radius_m,
    beta=BETA_DEFAULT,
    bins=60,
    omega_x_column=None,
    title=None,
    contact="paper",
):
    """Histograms of eps in speed windows with the analytic p_eps (seed paper Fig. 11).

    Parameters
    ----------
    df : pandas.DataFrame
        ``V_mps``, ``eps`` and optionally a column of the pre-impact Omega_x of Eq. (27)
        (``"Omega_x_radps"`` of ``monte_carlo_sec33``).
    V_centres_mps : sequence of float
        Window centres; impacts with ``|V - V_c| < dV`` enter a histogram.
    lam_per_m2, radius_m, asperity_radius_m, beta
        Parameters of p_eps (Eqs. (28)–(32)).
    omega_x_column : str, optional
        Name of that Omega_x column; None: curves for Omega_x = 0.
    contact : {"paper", "frictionless", "rough"}, optional
        Contact law of the analytic curves (``model.distribution``): "paper" is the
        seed's Fig. 11; "rough" has a curve only for ``Omega_x = 0`` (no
        ``omega_x_column``); with spins its histograms are drawn without curves.

    Returns
    -------
    matplotlib.figure.Figure
        The analytic curve of a window is the mean of ``p_eps(t; V_i, Omega_x_i)`` over
        (up to MAX_CURVE_STATES of) its impacts — the prediction for exactly the
        states in the histogram; without ``omega_x_column`` it is ``p_eps(t; V_c, 0)``.
    """
    V, e = _v_eps(df)
    W = None
    if omega_x_column is not None:
        V = np.asarray(df["V_mps"], dtype=float)
        e = np.asarray(df["eps"], dtype=float)
        W = np.asarray(df[omega_x_column], dtype=float)
        ok = np.isfinite(V) & np.isfinite(e) & np.isfinite(W)
        V, e, W = V[ok], e[ok], W[ok]
    dmin = math.inf
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    drawn = 0
    for j, Vc in enumerate(V_centres_mps):
        sel = np.abs(V - Vc) < dV_mps
        if sel.sum() < 20:
            continue
        es = e[sel]
        c = colours[j % len(colours)]
        dens, edges = np.histogram(es, bins=bins, density=True)
        mid = 0.5 * (edges[1:] + edges[:-1])
        dmin = min(dmin, dens[dens > 0].min())
        ax.semilogy(
            mid[dens > 0],
            dens[dens > 0],
            "o",
            ms=3,
            color=c,
            label=f"V = {Vc:g} ± {dV_mps:g} m/s (n = {sel.sum()})",
        )
        t = np.linspace(edges[0], edges[-1], 400)
        if W is not None and contact == "rough":
            drawn += 1  # no closed form for a sliding rough contact: histogram only
            continue
        if W is not None:
            idx = np.flatnonzero(sel)
            idx = idx[:: max(1, math.ceil(idx.size / MAX_CURVE_STATES))]
            p = np.mean(
                [
                    eps_pdf(
                        t,
                        V_mps=V[i],
                        Omega_x_radps=W[i],
                        lam_per_m2=lam_per_m2,
                        radius_m=radius_m,
                        asperity_radius_m=asperity_radius_m,
                        beta=beta,
                        contact=contact,
                    )
                    for i in idx
                ],
                axis=0,
            )
        else:
            p = eps_pdf(
                t,
                V_mps=Vc,
                lam_per_m2=lam_per_m2,
                radius_m=radius_m,
                asperity_radius_m=asperity_radius_m,
                beta=beta,
                contact=contact,
            )
        ok = np.isfinite(p) & (p > 0)
        ax.semilogy(t[ok], p[ok], "-", color=c, lw=1)
        drawn += 1
    if drawn:
        ax.set_ylim(bottom=dmin / 10)
    else:
        ax.text(0.5, 0.5, "no speed window with >= 20 impacts", ha="center", transform=ax.transAxes)
    ax.set_xlabel("coefficient of restitution ε")
    ax.set_ylabel("probability density")
    if drawn:
        ax.legend(fontsize=7)
    ax.set_title(title or "ε histograms and analytic p_ε, Eqs. (28)–(32) (cf. Fig. 11)")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ dumbbells
def fig8_eps_vs_V(df, *, L_over_R, bins=(120, 120)):
    """eps against V for a dumbbell, coloured by normalised frequency (seed paper Fig. 8).

    :func:`fig5_eps_vs_V` with the eccentricity and the fraction of negative eps in
    the title.

    Parameters
    ----------
    df : pandas.DataFrame
        Impact table with ``V_mps`` and ``eps`` (``simulate_scene``).
    L_over_R : float
        Eccentricity L/R̃ of the dumbbell (for the title).
    bins : (int, int)
    """
    _, e = _v_eps(df)
    neg = 100.0 * np.mean(e < 0) if e.size else 0.0
    return fig5_eps_vs_V(
        df,
        bins=bins,
        title=f"dumbbell L/R̃ = {L_over_R:g}: {e.size} impacts, {neg:.2f} % with ε < 0 (cf. Fig. 8)",
    )


def fig9_sigma_r(runs, *, dV_mps=DV_FIG6_MPS, n_min=30):
    """sigma_r(V) of Eq. (10) for several eccentricities on one axes (seed paper Fig. 9).

    Parameters
    ----------
    runs : dict
        ``{L_over_R: impact table}`` (``V_mps``, ``eps``).
    dV_mps : float
        Window half-width of Eq. (10), m/s (paper: 0.01).
    n_min : int
        Window centres holding fewer impacts are not drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    for q, df in sorted(runs.items()):
        V, e = _v_eps(df)
        if V.size < 2:
            continue
        tab = sigma_r(V, e, dV_mps=dV_mps)
        tab = tab[tab["n"] >= n_min]
        ax.plot(tab["V_mps"], tab["sigma_r"], "-", lw=1.2, label=f"L/R̃ = {q:g}")
    ax.set_xlabel("impact speed V (m/s)")
    ax.set_ylabel(f"σ_r, Eq. (10), δV = {dV_mps:g} m/s")
    ax.set_ylim(bottom=0)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("scatter of ε of dumbbells (cf. Fig. 9)", fontsize=10)
    fig.tight_layout()
    return fig
