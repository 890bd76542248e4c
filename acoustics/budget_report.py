"""Reports of the error budgets: the Markdown tables and the ``--json`` objects.

Rendering only, no analysis: :func:`budget_markdown` and :func:`budget_json` present the
scene budget of :func:`acoustics.budget.error_budget`; :func:`recording_markdown` and
:func:`recording_json` the timing budget of a recording of
:func:`acoustics.recording_budget.recording_budget`. The figures are
:mod:`acoustics.figures_budget`.
"""

from __future__ import annotations

import math

from acoustics.recording_budget import N_NEIGHBOURS

__all__ = ["budget_json", "budget_markdown", "recording_json", "recording_markdown"]

_JSON_KEYS = ("V_mps", "eps_bias", "eps_std", "rel_err_1m_eps", "seconds")


def budget_json(result: dict) -> dict:
    """The ``--json`` object: ``{"sources": {NAME: {V_mps, eps_bias, eps_std,
    rel_err_1m_eps, seconds}}, "total": {...}}`` (exactly these keys)."""

    def pick(part):
        return {k: part[k] for k in _JSON_KEYS}

    total = result.get("total")
    return {
        "sources": {name: pick(part) for name, part in result["sources"].items()},
        "total": pick(total) if total is not None else None,
    }


def _fmt(x, spec=".2e") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return format(x, spec)


_MD_HEADER = (
    "| source | V (m/s) | n | bias of ε | std of ε | rel. error of 1−ε | time (s) |\n"
    "|---|---:|---:|---:|---:|---:|---:|\n"
)


def _md_rows(name: str, part: dict) -> str:
    rows = []
    for k, V in enumerate(part["V_mps"]):
        sec = _fmt(part["seconds"], ".2f") if k == 0 else ""
        rows.append(
            f"| {name if k == 0 else ''} | {V:.3f} | {part['n'][k]} | "
            f"{_fmt(part['eps_bias'][k], '+.2e')} | {_fmt(part['eps_std'][k])} | "
            f"{_fmt(100 * part['rel_err_1m_eps'][k], '.3g')} % | {sec} |"
        )
    return "\n".join(rows) + "\n"


def budget_markdown(result: dict, *, title: str = "Error budget") -> str:
    """Markdown report of :func:`acoustics.budget.error_budget`: one row per source and V bin."""
    out = [f"## {title}\n\n", _MD_HEADER]
    for name, part in result["sources"].items():
        out.append(_md_rows(name, part))
    if result.get("total") is not None:
        out.append(_md_rows("**total**", result["total"]))
    out.append("\n")
    if result["sources"]:
        q = ", ".join(
            f"{v:.3f}: {_fmt(s)}"
            for v, s in zip(
                next(iter(result["sources"].values()))["V_mps"],
                result["quadrature_std"],
                strict=True,
            )
        )
        out.append(f"Quadrature sum of the single-source std's (V: std): {q}.\n\n")
    notes = []
    for name, part in [*result["sources"].items(), ("total", result.get("total"))]:
        if part is None:
            continue
        info = part["info"]
        bits = [f"{info['n_impacts']} simulated contacts"]
        if info.get("n_merged"):
            bits.append(f"{info['n_merged']} merged as double contacts")
        if info.get("n_drops_off_plate"):
            bits.append(f"{info['n_drops_off_plate']} drops cut where the bead left the plate")
        if "n_missed" in info:
            bits.append(
                f"{info['n_missed']} missed / {info['n_spurious']} spurious detections "
                f"at {info['fs_Hz']:.0f} Hz, onsets picked "
                f"{info['onset_offset_median_s'] * 1e6:.1f} µs after the true arrival "
                f"(median) with {info['onset_jitter_s'] * 1e6:.1f} µs std"
            )
            if "eps_err_coverage" in info:
                bits.append(
                    f"|error| ≤ the detector's eps_err for "
                    f"{100 * info['eps_err_coverage']:.0f} % of ε (68 % if calibrated)"
                )
        if "travel_time_spread_s" in info:
            bits.append(
                f"travel times to the sensor range over {info['travel_time_spread_s'] * 1e6:.1f} µs"
            )
        if "eq1_eps_std" in info:
            bits.append(
                "std of Eq. (1) ε (velocities, as Figs. 6/9) per bin: "
                + ", ".join(_fmt(x) for x in info["eq1_eps_std"])
            )
        secs = [f"{k[8:]} {v:.2f} s" for k, v in info.items() if k.startswith("seconds_")]
        notes.append(f"- {name}: {', '.join(bits)}; {', '.join(secs)}.\n")
    out.extend(notes)
    out.append(
        f"\nBias and std are of ε_meas − ε_ref per V bin (true pre-impact speed); ε_ref is "
        f"Eq. (9) with the un-worn β = {result['beta']:.4g} (location: Eq. (2) on the impact "
        "times; timing: Eq. (2) on the true arrival times). Rel. error of 1−ε = "
        "√(bias² + std²) / (1 − ⟨ε_ref⟩).\n"
    )
    return "".join(out)


def recording_json(rb: dict) -> dict:
    """The ``--json`` object of ``budget --recording``: timing part, residual, particle."""
    keys_t = ("V_mps", "n", "eps_pick_std", "rel_err_1m_eps_pick")
    keys_r = (
        "V_mps",
        "n",
        "eps_resid_std",
        "eps_resid_std_err",
        "eps_resid_robust_std",
        "rel_err_1m_eps_resid",
    )
    keys_p = ("V_mps", "particle_std", "particle_std_err", "particle_upper", "timing_explains_all")
    return {
        "sources": {"timing": {k: rb[k] for k in keys_t}},
        "residual": {k: rb[k] for k in keys_r},
        "particle": {k: rb[k] for k in keys_p},
        "overall": rb["overall"],
        "fit": rb["fit"],
        "verdict": rb["verdict"],
    }


def recording_markdown(rb: dict, *, title: str = "Timing budget of a recording") -> str:
    """Markdown report of :func:`acoustics.recording_budget.recording_budget`."""
    f = rb["fit"]
    out = [
        f"## {title}\n\n",
        f"{rb['n_used']} of {rb['n_rows']} impacts used (unflagged, with ε), V = "
        f"{f['V_range_mps'][0]:.3f}–{f['V_range_mps'][1]:.3f} m/s. Residuals about "
        + (
            f"the leave-one-out running median of the {N_NEIGHBOURS} impacts nearest in V"
            if rb.get("smooth") == "median"
            else "the fitted law"
        )
        + f" (fitted law for reference: ε(V) = 1 − {f['delta']:.4g}·V^{f['eta']:.3g}).\n\n",
        "| V (m/s) | n | pick std of ε (timing) | residual std of ε | robust residual std |"
        " left for the particle | rel. error of 1−ε (timing) | timing explains all (2σ) |\n",
        "|---:|---:|---:|---:|---:|---:|---:|:---:|\n",
    ]

    def row(label, p):
        if p["timing_explains_all"] is None:
            return f"| {label} | {p['n']} | – | – | – | – | – | – |\n"
        part = (
            f"< {_fmt(p['particle_upper'])}"
            if p["timing_explains_all"]
            else f"{_fmt(p['particle_std'])} ± {_fmt(p['particle_std_err'], '.1e')}"
        )
        return (
            f"| {label} | {p['n']} | {_fmt(p['eps_pick_std'])} | "
            f"{_fmt(p['eps_resid_std'])} ± {_fmt(p['eps_resid_std_err'], '.1e')} | "
            f"{_fmt(p['eps_resid_robust_std'])} | {part} | "
            f"{_fmt(100 * p['rel_err_1m_eps_pick'], '.3g')} % | "
            f"{'yes' if p['timing_explains_all'] else 'no'} |\n"
        )

    keys = [k for k in rb if isinstance(rb[k], list) and k != "V_mps"]
    for b, V in enumerate(rb["V_mps"]):
        out.append(row(f"{V:.3f}", {k: rb[k][b] for k in keys}))
    out.append(row("all", rb["overall"]))
    out.append(f"\nVerdict: {rb['verdict']}.\n")
    return "".join(out)
