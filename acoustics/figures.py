"""Figure of one analysed recording: waveform with the impacts, and eps against V.

:func:`analysis_figure` returns a :class:`matplotlib.figure.Figure` (no pyplot state);
``bouncelab analyse --plot`` saves it with :func:`bouncelab.outputs.save_figure`.

References
----------
Seed paper Fig. 2 (top): eps(V) with the running median and the 90 % band.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from model.stats import running_quantiles

# flags that make an impact or its eps suspect (drawn in orange); "end", "clipped" and
# "eps>1" are information, not doubt
SUSPECT_FLAGS = {"missed?", "double?", "unresolved", "isolated", "short"}


def _speed_window(V: np.ndarray) -> float:
    """Half-width of the running-quantile window: 0.01 m/s (paper) or wider for few points."""
    if V.size < 2:
        return 0.01
    return max(0.01, float(np.ptp(V)) / max(4.0, V.size / 10.0))


def analysis_figure(
    table: pd.DataFrame, *, waveform: tuple | None = None, title: str | None = None
) -> Figure:
    """Waveform with the detected impacts marked (top) and eps against V (bottom).

    Parameters
    ----------
    table : DataFrame
        Impact table of :func:`acoustics.pipeline.analyse_recording`.
    waveform : (t_s, values), optional
        The recording (e.g. :func:`acoustics.io.read_envelope`: a min/max envelope for
        long files); without it only the impact amplitudes are drawn.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(10, 7.5))
    ax1, ax2 = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1, 1.2]})
    if waveform is not None:
        ax1.plot(np.asarray(waveform[0]), np.asarray(waveform[1]), lw=0.4, color="0.35")
    t = table["tau_s"].to_numpy(float)
    flagged = np.array(
        [bool(set(f.split(";")) & SUSPECT_FLAGS) for f in table["flag"].astype(str)], dtype=bool
    )
    if t.size:
        amp = table["amplitude"].to_numpy(float)
        ax1.vlines(
            t[~flagged],
            0,
            amp[~flagged],
            color="tab:blue",
            lw=0.8,
            label=f"{int((~flagged).sum())} impacts",
        )
        if flagged.any():
            ax1.vlines(
                t[flagged],
                0,
                amp[flagged],
                color="tab:orange",
                lw=0.8,
                label=f"{int(flagged.sum())} flagged",
            )
        ax1.legend(loc="upper right", fontsize=8)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("signal (full scale)")
    ax1.set_title(title or "recording and detected impacts (bars: high-passed amplitude)")
    V = table["V_mps"].to_numpy(float)
    e = table["eps"].to_numpy(float)
    ok = np.isfinite(V) & np.isfinite(e)
    if ok.any():
        good = ok & ~flagged
        ax2.errorbar(
            V[good],
            e[good],
            yerr=table["eps_err"].to_numpy(float)[good],
            fmt=".",
            ms=3,
            lw=0.6,
            color="0.3",
            label=f"{int(good.sum())} eps",
        )
        if (ok & flagged).any():
            ax2.plot(
                V[ok & flagged], e[ok & flagged], "x", ms=4, color="tab:orange", label="flagged"
            )
        if ok.sum() >= 3:
            q = running_quantiles(V[ok], e[ok], dV_mps=_speed_window(V[ok]))
            ax2.plot(q["V_mps"], q["q50"], "-", color="tab:red", lw=1.5, label="running median")
            ax2.plot(q["V_mps"], q["q05"], "--", color="tab:red", lw=1, label="5 % / 95 %")
            ax2.plot(q["V_mps"], q["q95"], "--", color="tab:red", lw=1)
        ax2.legend(loc="lower left", fontsize=8)
    else:
        ax2.text(0.5, 0.5, "no COR measured", ha="center", va="center", transform=ax2.transAxes)
    ax2.set_xlabel("impact speed V (m/s)")
    ax2.set_ylabel("coefficient of restitution ε")
    fig.tight_layout()
    return fig
