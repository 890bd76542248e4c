"""Figures of the cooling gas (seed paper Fig. 12)."""

from __future__ import annotations

import numpy as np


def cooling_figure(
    tau,
    T,
    *,
    T_theory=None,
    T0=1.0,
    k_fit=None,
    tau0_fit=None,
    label="DSMC",
    theory_label="kinetic theory",
    title=None,
):
    """Seed paper Fig. 12: ``T(tau)`` log–log with theory and the asymptotes tau^-2, tau^-5/3.

    Parameters
    ----------
    tau, T : ndarray, shape (n,)
        Simulated times and temperatures (``tau = 0`` is dropped on the log axis).
    T_theory : ndarray, shape (n,), optional
        Theory at the same times (full line).
    T0 : float
        Initial temperature: the asymptotes ``T0 (tau/tau_a)^-2`` and ``T0 (tau/tau_a)^-5/3``
        are drawn through 3x the last simulated point (dashed, for reference).
    k_fit, tau0_fit : float, optional
        A fit ``T0/(1 + tau/tau0)^k`` to draw (dotted) and quote in the legend (Eq. (56)).

    Returns
    -------
    matplotlib.figure.Figure

    References
    ----------
    Seed paper Fig. 12, Eqs. (52), (56).
    """
    from matplotlib.figure import Figure

    tau = np.asarray(tau, dtype=float)
    T = np.asarray(T, dtype=float)
    pos = tau > 0
    fig = Figure(figsize=(6.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    step = max(1, int(pos.sum() // 60))  # at most ~60 symbols
    ax.loglog(tau[pos][::step], T[pos][::step] / T0, "o", ms=4, mfc="none", label=label)
    if T_theory is not None:
        ax.loglog(
            tau[pos], np.asarray(T_theory)[pos] / T0, "-", color="k", lw=1.2, label=theory_label
        )
    if k_fit is not None and tau0_fit is not None:
        ax.loglog(
            tau[pos],
            (1 + tau[pos] / tau0_fit) ** (-k_fit),
            ":",
            color="C3",
            label=f"fit $T_0/(1+\\tau/\\tau_f)^{{{k_fit:.3f}}}$",
        )
    t_end, T_end = tau[pos][-1], T[pos][-1] / T0
    late = tau[pos] >= tau[pos][-1] * 1e-3
    for k, style, name in (
        (2.0, "--", "Haff, $\\tau^{-2}$"),
        (5.0 / 3.0, "-.", "viscoelastic, $\\tau^{-5/3}$"),
    ):
        line = 3.0 * T_end * (tau[pos] / t_end) ** (-k)  # offset x3 above the data
        keep = late & (line <= 1.0)  # reference lines only below T0
        ax.loglog(tau[pos][keep], line[keep], style, color="0.5", lw=1, label=name)
    ax.set_xlabel("time $\\tau$")
    ax.set_ylabel("$T/T_0$")
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="major", alpha=0.3)
    return fig
