"""Figures of the error budget: each source's contribution against impact speed.

The figure functions return a matplotlib Figure; the command line saves it
(:func:`bouncelab.outputs.save_figure`).

References
----------
Seed paper Sec. 2.1 (the error sources) and Fig. 9 (σ_r(V) of eccentric particles).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

_STYLE = {
    "timing": dict(color="tab:blue", marker="o"),
    "location": dict(color="tab:cyan", marker="v"),
    "air_drag": dict(color="tab:green", marker="s"),
    "wear": dict(color="tab:olive", marker="D"),
    "roughness": dict(color="tab:orange", marker="^"),
    "eccentricity": dict(color="tab:red", marker="P"),
    "total": dict(color="black", marker="*"),
}


def _positive(values):
    """NaN for non-positive or missing values (log axes)."""
    a = np.array([np.nan if v is None else v for v in values], dtype=float)
    a[~(a > 0)] = np.nan
    return a


def budget_figure(result: dict, *, title: str | None = None) -> Figure:
    """Each source's std and abs(bias) of ε (left) and rel. error of 1 − ε (right) vs V, log y.

    Parameters
    ----------
    result : dict
        Output of :func:`acoustics.budget.error_budget`.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    ax_e, ax_r = fig.subplots(1, 2)
    parts = dict(result["sources"])
    if result.get("total") is not None:
        parts["total"] = result["total"]
    for name, part in parts.items():
        style = _STYLE.get(name, {})
        V = np.asarray(part["V_mps"], dtype=float)
        ax_e.plot(V, _positive(part["eps_std"]), "-", label=f"{name} std", **style)
        ax_e.plot(V, _positive(np.abs(_nan(part["eps_bias"]))), ":", mfc="none", **style)
        ax_r.plot(V, 100 * _positive(part["rel_err_1m_eps"]), "-", label=name, **style)
    ax_e.set_yscale("log")
    ax_r.set_yscale("log")
    ax_e.set_xlabel("impact speed V (m/s)")
    ax_r.set_xlabel("impact speed V (m/s)")
    ax_e.set_ylabel("error of ε: std (solid), |bias| (dotted)")
    ax_r.set_ylabel("RMS error of 1 − ε / (1 − ε)  (%)")
    ax_r.axhspan(20, 50, color="0.9", zorder=0, label="20–50 % (seed paper, L/R̃ = 0.02)")
    for ax in (ax_e, ax_r):
        ax.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize="small")
    ax_r.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def _nan(values):
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def recording_budget_figure(table, rb: dict, *, title: str | None = None) -> Figure:
    """ε against V with the smooth law (left); per-bin timing, residual, particle std (right).

    Parameters
    ----------
    table : pandas.DataFrame
        The analysed impact table the budget was computed from (``V_mps``, ``eps``).
    rb : dict
        Output of :func:`acoustics.recording_budget.recording_budget`.
    """
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    ax_d, ax_s = fig.subplots(1, 2)
    V = np.asarray(table["V_mps"], dtype=float)
    eps = np.asarray(table["eps"], dtype=float)
    ax_d.plot(V, eps, ".", color="0.3", label="measured ε")
    f = rb["fit"]
    if "smooth_curve" in rb:
        c = rb["smooth_curve"]
        ax_d.plot(
            c["V_mps"],
            c["eps"],
            "-",
            color="tab:orange",
            label="running median (leave-one-out)"
            if rb.get("smooth") == "median"
            else "smooth law",
        )
    vv = np.geomspace(*f["V_range_mps"], 200)
    ax_d.plot(
        vv,
        1 - f["delta"] * vv ** f["eta"],
        "--",
        color="tab:red",
        label=f"1 − {f['delta']:.3g} V^{f['eta']:.3g}",
    )
    ax_d.set_xlabel("impact speed V (m/s)")
    ax_d.set_ylabel("ε")
    ax_d.legend(fontsize="small")
    Vb = np.asarray(rb["V_mps"], dtype=float)
    ax_s.plot(Vb, _positive(rb["eps_pick_std"]), "o-", color="tab:blue", label="timing (pick)")
    ax_s.plot(Vb, _positive(rb["eps_resid_std"]), "s-", color="black", label="residual scatter")
    ax_s.plot(
        Vb, _positive(rb["particle_std"]), "^-", color="tab:orange", label="left for the particle"
    )
    ax_s.set_yscale("log")
    ax_s.set_xlabel("impact speed V (m/s)")
    ax_s.set_ylabel("std of ε")
    ax_s.legend(fontsize="small")
    for ax in (ax_d, ax_s):
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig
