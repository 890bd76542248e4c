"""Error budget of a simulated COR measurement, one error source at a time (seed paper Sec. 2.1).

The seed paper lists six sources of error of the COR measured from the sound of a
bouncing ball (Sec. 2.1): the uncertainty of the impact time picked from the sound,
the different locations of consecutive impacts, air drag, wear, surface roughness
and eccentricity. Its point is that an error that looks small against ε is large
against the inelasticity ``1 - ε``: σ = 5×10⁻³ is 20–50 % of ``1 - ε`` for a glass bead
with L/R̃ = 0.02 (Sec. 2.3.2).

This module holds one analysis, the *scene* budget: :func:`error_budget` measures each
source on its own by simulating the scene with only that source switched on (all others
ideal: a perfect sphere, no drag, no wear, every impact at the same place, exact impact
times) and analysing the result end to end, then with all the scene's sources on
together. The budget of a *real* recording (what its timing explains, from the data
alone) is :mod:`acoustics.recording_budget`; the Markdown and JSON reports of both are
:mod:`acoustics.budget_report`; the figures :mod:`acoustics.figures_budget`.

Definitions (every source, every V bin)
---------------------------------------
For every impact ``i`` (of a sequence, ``2 <= i <= n-1``, so that Eq. (2) is defined)

* ``V_i`` is the true pre-impact normal speed of the centre of mass (simulation);
  bins are formed in ``V_i``;
* ``ε_meas,i`` is Eq. (2), ``(τ_{i+1} − τ_i)/(τ_i − τ_{i−1})``, on the times the
  measurement sees (impact times; arrival times at the sensor for ``location``;
  onsets detected in the synthesised recording for ``timing``);
* ``ε_ref,i`` is the reference the error is measured against:

  - ``roughness``, ``eccentricity``, ``air_drag``, ``wear`` and ``total``:
    ``ε_n(V_i)``, Eq. (9) with the un-worn β of the ball, i.e. the COR a perfect,
    un-worn sphere has at the same impact speed (for a perfect sphere without
    drag Eq. (2) on its impact times gives exactly this; tested to 1e-12);
  - ``location``: Eq. (2) on the *impact* times of the same simulated trajectory, so
    that the row holds only what the travel times add (the body's own scatter is the
    ``roughness``/``eccentricity`` row);
  - ``timing``: Eq. (2) on the true arrival times of the same synthesised impacts;

* the error ``e_i = ε_meas,i − ε_ref,i``; in each V bin
  ``eps_bias = mean(e)``, ``eps_std = std(e)`` (ddof = 1), and
  ``rel_err_1m_eps = sqrt(eps_bias² + eps_std²) / (1 − mean(ε_ref))``: the RMS error of
  the inelasticity ``1 − ε`` relative to the true inelasticity.

Bins with fewer than ``min_per_bin`` values give NaN (``null`` in JSON).

Contacts closer together than ``merge_s`` (a rapid double contact of an eccentric
particle) are heard as one impact: for the sources measured on impact times they are
merged into the first one (its time, its pre-impact speed), as the detector does. A drop
is cut at its first impact off the plate (the ball has rolled off). For ``timing`` the
report also says how often the error lies within the detector's own propagated
``eps_err`` (68 % if its ``tau_err_s`` is a calibrated 1-sigma error): the check of what
:func:`acoustics.recording_budget.recording_budget` relies on for real recordings.

References
----------
Seed paper (Gunkelmann et al.), Sec. 2.1 (the six error sources, the relative error of
``1 − ε``), Eq. (1), Eq. (2), Eq. (9), Eq. (10), Sec. 2.3.2 and Fig. 9.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import pandas as pd

from acoustics.budget_bins import MIN_PER_BIN, bin_count, checked_edges, log_edges
from acoustics.onset import DetectorSettings, settings_from_options
from model.constants import G_MPS2  # gravitational acceleration used by Eq. (2)
from model.errors import ParameterError, SceneError

#: Names of the error sources, in the order the seed paper lists them (Sec. 2.1).
SOURCES = ("timing", "location", "air_drag", "wear", "roughness", "eccentricity")

# contacts closer than the detector's shortest resolved flight (2.5 ms) are one impact
MERGE_S = DetectorSettings().min_interval_s
MATCH_S = 0.5e-3  # 0.5 ms: a detected onset this close to a true arrival is that impact
N_BINS = 6  # default number of (logarithmic) V bins

# Sections that switch a mechanical error source on (absent section = not modelled).
_OPTIONAL_PHYSICS = ("roughness", "eccentricity", "air", "wear")
# What each part simulates: physics sections kept, and whether the ball may move
# horizontally (release spread and spin) between impacts.
_PART_PHYSICS = {
    "timing": ((), False),
    "location": (("roughness", "eccentricity"), True),
    "air_drag": (("air",), False),
    "wear": (("wear",), False),
    "roughness": (("roughness",), True),
    "eccentricity": (("eccentricity",), True),
    "total": (_OPTIONAL_PHYSICS, True),
}


# ----------------------------------------------------------------------------- scene
def declared_sources(scene: dict) -> list[str]:
    """The error sources a validated scene declares, in :data:`SOURCES` order.

    ``timing`` needs ``[recording]`` (and the renderer's ``[plate]``/``[noise]``),
    ``location`` needs ``[plate]`` and something that moves the ball horizontally
    (roughness, eccentricity, spin or a release spread in ``[drop]``), ``air_drag``
    needs ``[air]``, ``wear`` needs ``[wear]``; ``roughness`` and ``eccentricity`` their
    own sections.
    """
    drop = scene.get("drop") or {}
    moves = (
        "roughness" in scene
        or "eccentricity" in scene
        or (drop.get("spin_radps") or 0.0) > 0.0
        or (drop.get("horizontal_spread_m") or 0.0) > 0.0
    )
    have = {
        "timing": "recording" in scene,
        "location": "plate" in scene and moves,
        "air_drag": "air" in scene,
        "wear": "wear" in scene,
        "roughness": "roughness" in scene,
        "eccentricity": "eccentricity" in scene,
    }
    return [s for s in SOURCES if have[s]]


def _part_scene(scene: dict, part: str) -> dict:
    """Copy of ``scene`` with only the physics of ``part`` switched on."""
    keep, moves = _PART_PHYSICS[part]
    out = copy.deepcopy(scene)
    for name in _OPTIONAL_PHYSICS:
        if name not in keep:
            out.pop(name, None)
    if not moves and "drop" in out:
        out["drop"]["horizontal_spread_m"] = 0.0
        out["drop"]["spin_radps"] = 0.0
    return out


def reference_beta(scene: dict) -> float:
    """β of the un-worn ball, as the simulation resolves it (:func:`model.simulate.scene_beta`)."""
    from model.simulate import scene_beta, scene_body

    return float(scene_beta(scene, mass_kg=scene_body(scene).mass_kg))


def reference_eps(V_mps, scene: dict) -> np.ndarray:
    """ε_n(V) of Eq. (9) for the un-worn perfect sphere of ``scene`` (the budget's reference)."""
    from model.cor import eps_pade14

    return np.asarray(
        eps_pade14(np.asarray(V_mps, dtype=float), beta=reference_beta(scene)), dtype=float
    )


# ------------------------------------------------------------------------ arithmetic
def _eq2_per_sequence(sequence, tau_s, tau_err_s, column: int) -> np.ndarray:
    """One output column of :func:`acoustics.sequence.eps_and_error`, sequence by sequence."""
    from acoustics.sequence import eps_and_error

    seq = np.asarray(sequence)
    tau = np.asarray(tau_s, dtype=float)
    err = np.zeros(tau.shape) if tau_err_s is None else np.asarray(tau_err_s, dtype=float)
    out = np.full(tau.shape, np.nan)
    if tau.size == 0:
        return out
    starts = np.flatnonzero(np.r_[True, seq[1:] != seq[:-1], True])
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        with np.errstate(divide="ignore", invalid="ignore"):
            out[a:b] = eps_and_error(tau[a:b], err[a:b])[column]
    out[~np.isfinite(out)] = np.nan
    return out


def eq2_eps(sequence, tau_s) -> np.ndarray:
    """Eq. (2) within each sequence: ``ε_i = (τ_{i+1} − τ_i)/(τ_i − τ_{i−1})``.

    A thin wrapper of :func:`acoustics.sequence.eps_and_error` over the sequences of a
    table whose sequences are already known (the truth), so that a missing time (NaN)
    only spoils its neighbours instead of re-splitting the sequence.

    Parameters
    ----------
    sequence : array_like, shape (n,)
        Sequence label of each impact; rows sorted by sequence, then time.
    tau_s : array_like, shape (n,)
        Impact (or arrival, or detected) times in seconds; NaN for a missing impact.

    Returns
    -------
    ndarray, shape (n,)
        ε of each impact; NaN for the first and last impact of a sequence and next to
        a missing time.

    References
    ----------
    Seed paper Eq. (2).
    """
    return _eq2_per_sequence(sequence, tau_s, None, 3)


def eq2_eps_err(sequence, tau_s, tau_err_s) -> np.ndarray:
    """The propagated ``eps_err`` of :func:`eq2_eps` for 1-sigma timing errors ``tau_err_s``."""
    return _eq2_per_sequence(sequence, tau_s, tau_err_s, 4)


def merge_close_contacts(impacts: pd.DataFrame, *, merge_s: float = MERGE_S) -> pd.DataFrame:
    """Merge contacts less than ``merge_s`` after the previous one into it.

    A rapid double contact (one sphere of a dumbbell, then the other) is one sound to a
    detector. The merged impact keeps the time, place and pre-impact speed of the first
    contact; ``n_contacts`` counts what was merged. ``impacts`` is a simulation table
    (``sequence, i, t_s, V_mps, ...``) sorted by sequence and time.
    """
    if impacts.empty:
        return impacts.assign(n_contacts=np.zeros(0, dtype=int))
    seq = impacts["sequence"].to_numpy()
    t = impacts["t_s"].to_numpy(dtype=float)
    new = np.r_[True, (seq[1:] != seq[:-1]) | (np.diff(t) >= merge_s)]
    group = np.cumsum(new) - 1
    out = impacts.loc[new].copy()
    out["n_contacts"] = np.bincount(group)
    return out.reset_index(drop=True)


def default_V_edges(scene: dict, *, n_bins: int = N_BINS) -> np.ndarray:
    """Logarithmic V bins from ``[drop] v_min_mps`` to the first impact speed √(2 g h_max)."""
    drop = scene.get("drop") or {}
    h = drop.get("height_m") or (0.1, 0.1)
    lo = float(drop.get("v_min_mps") or 0.1)
    hi = math.sqrt(2.0 * G_MPS2 * float(max(h)))
    if not hi > lo:
        raise SceneError(
            f"[drop] v_min_mps = {lo:g} m/s is not below the first impact speed "
            f"{hi:.3g} m/s of height_m: nothing to measure"
        )
    return log_edges(lo, hi * 1.0001, n_bins)


def _valid_edges(V_bins, scene) -> np.ndarray:
    if V_bins is None:
        return default_V_edges(scene)
    n_bins = bin_count(V_bins, max_bins=1000)
    if n_bins is not None:
        return default_V_edges(scene, n_bins=n_bins)
    return checked_edges(V_bins)


def bin_errors(V_mps, err, eps_ref, edges, *, min_per_bin: int = MIN_PER_BIN) -> dict:
    """Bias, std and relative error of ``1 − ε`` of the errors ``err`` in V bins.

    Parameters
    ----------
    V_mps, err, eps_ref : array_like, shape (n,)
        True impact speed, error ``ε_meas − ε_ref`` and reference ``ε_ref`` per impact;
        non-finite rows are ignored.
    edges : ndarray, shape (m + 1,)
        V bin edges (m/s).

    Returns
    -------
    dict of lists, each of length m
        ``V_mps`` (geometric bin centres), ``n``, ``eps_bias``, ``eps_bias_err``
        (std/√n), ``eps_std``, ``eps_ref``, ``rel_err_1m_eps`` (see the module docstring).
    """
    V = np.asarray(V_mps, dtype=float)
    e = np.asarray(err, dtype=float)
    r = np.asarray(eps_ref, dtype=float)
    ok = np.isfinite(V) & np.isfinite(e) & np.isfinite(r)
    V, e, r = V[ok], e[ok], r[ok]
    which = np.searchsorted(edges, V, side="right") - 1
    m = len(edges) - 1
    out = {
        k: []
        for k in ("V_mps", "n", "eps_bias", "eps_bias_err", "eps_std", "eps_ref", "rel_err_1m_eps")
    }
    for b in range(m):
        sel = which == b
        n = int(sel.sum())
        out["V_mps"].append(
            float(math.sqrt(edges[b] * edges[b + 1]) if edges[b] > 0 else 0.5 * edges[b + 1])
        )
        out["n"].append(n)
        if n < max(min_per_bin, 2):
            for k in ("eps_bias", "eps_bias_err", "eps_std", "eps_ref", "rel_err_1m_eps"):
                out[k].append(math.nan)
            continue
        bias = float(e[sel].mean())
        std = float(e[sel].std(ddof=1))
        ref = float(r[sel].mean())
        out["eps_bias"].append(bias)
        out["eps_bias_err"].append(std / math.sqrt(n))
        out["eps_std"].append(std)
        out["eps_ref"].append(ref)
        out["rel_err_1m_eps"].append(math.hypot(bias, std) / (1.0 - ref) if ref < 1.0 else math.nan)
    return out


# --------------------------------------------------------------------- the pieces
def _simulate(scene: dict, rng) -> pd.DataFrame:
    from model.simulate import simulate_scene

    df = simulate_scene(scene, rng=rng)
    if not isinstance(df, pd.DataFrame):
        df = pd.DataFrame(df)
    return df.sort_values(["sequence", "t_s"], kind="stable").reset_index(drop=True)


def _arrival_times_s(impacts: pd.DataFrame, scene: dict) -> tuple[np.ndarray, np.ndarray]:
    """Impact and arrival times at sensor 0 of every row, on the synthesiser's time axis.

    Uses the synthesiser's own schedule (release times, plate coordinates, flexural
    wave speed of :func:`acoustics.synth.check_measurement_scene`), so that the
    ``location`` row sees exactly the travel times the rendered recordings have.
    """
    from acoustics.synth import check_measurement_scene, schedule_impacts

    setup = check_measurement_scene(scene)
    sched, _timing = schedule_impacts(impacts, setup)
    pos = _row_positions(impacts, sched)
    return sched["t_impact_s"].to_numpy(float)[pos], sched["tau_s"].to_numpy(float)[pos]


def _keep_on_plate(impacts: pd.DataFrame, scene: dict) -> tuple[pd.DataFrame, int]:
    """Cut each drop at its first impact off the plate (the ball has rolled off: the
    sequence ends there); returns the kept impacts and the number of drops cut."""
    from acoustics.synth import check_measurement_scene

    setup = check_measurement_scene(scene)
    (a, b), (x0, y0) = setup.plate_size_m, setup.drop_xy_m
    x = impacts["x_m"].to_numpy(float) + x0
    y = impacts["y_m"].to_numpy(float) + y0
    off = pd.Series((x < 0) | (x > a) | (y < 0) | (y > b), index=impacts.index)
    gone = off.groupby(impacts["sequence"]).cummax()
    n_cut = int(impacts.loc[gone.to_numpy(), "sequence"].nunique())
    return impacts.loc[~gone.to_numpy()].reset_index(drop=True), n_cut


def _row_positions(impacts: pd.DataFrame, other: pd.DataFrame) -> np.ndarray:
    """Row of ``other`` holding each (sequence, i) of ``impacts``."""
    key = pd.MultiIndex.from_frame(impacts[["sequence", "i"]])
    pos = pd.MultiIndex.from_frame(other[["sequence", "i"]]).get_indexer(key)
    if np.any(pos < 0):
        raise RuntimeError("the synthesiser's table lost impacts (sequence, i)")
    return pos


def _render_and_detect(
    impacts: pd.DataFrame, scene: dict, rng, detector: dict
) -> tuple[np.ndarray, dict]:
    """Synthesise the recording of ``impacts``, detect its onsets, match them to the truth.

    The onsets and their errors come from :func:`acoustics.pipeline.detect_with_errors`
    (what ``bouncelab analyse`` times); Eq. (2) is then taken on the true sequences, so
    that the row holds the onset-timing error and not the sequence bookkeeping of ``impact_table``.

    Returns the detected onset time of every row of ``impacts`` (NaN if missed) on the
    recording's time axis, and a dict with the true arrival times (same axis), counts of
    missed and spurious detections and the sub-step run times.
    """
    from acoustics.pipeline import detect_with_errors
    from acoustics.synth import render_recording

    t0 = time.perf_counter()
    samples, fs_Hz, truth = render_recording(impacts, scene, rng=rng)
    if not isinstance(samples, np.ndarray):
        samples = np.concatenate([np.asarray(b) for b in samples])
    samples = np.asarray(samples, dtype=float)
    if samples.ndim == 2:
        samples = samples[:, 0]
    t1 = time.perf_counter()
    opts = dict(detector)
    method = opts.pop("method", "aic")
    err_opts = {
        k: opts.pop(k) for k in ("error_method", "n_shift", "n_boot", "interp", "seed") if k in opts
    }
    table = detect_with_errors(
        samples,
        fs_Hz=fs_Hz,
        method=method,
        settings=settings_from_options(**opts),
        **err_opts,
    )
    t2 = time.perf_counter()

    truth = truth.reset_index(drop=True)
    arrival = truth["tau_s"].to_numpy(float)[_row_positions(impacts, truth)]

    order = np.argsort(table["tau_s"].to_numpy(float)) if len(table) else np.zeros(0, int)
    det = table["tau_s"].to_numpy(float)[order] if len(table) else np.zeros(0)
    det_err = (
        table["tau_err_s"].to_numpy(float)[order]
        if "tau_err_s" in table.columns
        else np.full(det.size, np.nan)
    )
    detected = np.full(arrival.shape, np.nan)
    detected_err = np.full(arrival.shape, np.nan)
    used = np.zeros(det.size, dtype=bool)
    if det.size:
        j = np.clip(np.searchsorted(det, arrival), 1, det.size) - 1
        cand = np.stack([j, np.minimum(j + 1, det.size - 1)])
        dist = np.abs(det[cand] - arrival)
        best = cand[np.argmin(dist, axis=0), np.arange(arrival.size)]
        close = np.abs(det[best] - arrival) < MATCH_S
        # one detection per true impact: the nearest true arrival wins
        order = np.argsort(np.abs(det[best] - arrival))
        for k in order:
            if close[k] and not used[best[k]]:
                detected[k] = det[best[k]]
                detected_err[k] = det_err[best[k]]
                used[best[k]] = True
    off = detected - arrival
    off = off[np.isfinite(off)]
    info = {
        "arrival_s": arrival,
        "tau_err_s": detected_err,
        "onset_offset_median_s": float(np.median(off)) if off.size else math.nan,
        "onset_jitter_s": float(np.std(off)) if off.size > 1 else math.nan,
        "n_missed": int(np.isnan(detected).sum()),
        "n_spurious": int((~used).sum()),
        "seconds_render": t1 - t0,
        "seconds_detect": t2 - t1,
        "fs_Hz": float(fs_Hz),
    }
    return detected, info


def _run_part(part: str, scene: dict, rng, *, merge_s: float, detector: dict) -> dict:
    """Simulate and measure one part; returns per-impact V, error, reference and timings."""
    t0 = time.perf_counter()
    sub = _part_scene(scene, part)
    raw = _simulate(sub, rng)
    t_sim = time.perf_counter() - t0
    imp = merge_close_contacts(raw, merge_s=merge_s) if part != "timing" else raw
    n_merged = len(raw) - len(imp)
    # the synthesiser always has a plate (default 0.3 m x 0.3 m when [plate] is absent)
    # and drops every impact from the first one off it: cut here the same way
    on_plate = "plate" in scene or "recording" in scene
    if on_plate and part in ("timing", "location", "total"):
        imp, info_cut = _keep_on_plate(imp, sub)
    else:
        info_cut = 0
    seq = imp["sequence"].to_numpy()
    V = imp["V_mps"].to_numpy(float)
    t_imp = imp["t_s"].to_numpy(float)
    info = {
        "n_impacts": int(len(raw)),
        "n_merged": int(n_merged),
        "n_drops_off_plate": info_cut,
        "seconds_simulate": t_sim,
    }
    if part in ("timing", "total") and "recording" in scene:
        detected, det_info = _render_and_detect(imp, sub, rng, detector)
        info.update({k: v for k, v in det_info.items() if k not in ("arrival_s", "tau_err_s")})
        if part == "timing":
            ref = eq2_eps(seq, det_info["arrival_s"])
        else:
            ref = reference_eps(V, scene)
        meas = eq2_eps(seq, detected)
        if part == "timing":
            # calibration of the detector's own uncertainty: the share of |error| <= eps_err
            # (68 % if tau_err_s is a calibrated 1-sigma error)
            eps_err = eq2_eps_err(seq, detected, det_info["tau_err_s"])
            ok = np.isfinite(eps_err) & np.isfinite(meas - ref)
            info["eps_err_coverage"] = (
                float(np.mean(np.abs(meas - ref)[ok] <= eps_err[ok])) if ok.any() else math.nan
            )
    elif part == "location" or (part == "total" and "location" in declared_sources(scene)):
        t_abs, arrival = _arrival_times_s(imp, sub)
        meas = eq2_eps(seq, arrival)
        ref = eq2_eps(seq, t_abs) if part == "location" else reference_eps(V, scene)
        travel = arrival - t_abs
        info["travel_time_spread_s"] = float(np.ptp(travel)) if travel.size else 0.0
    else:
        meas = eq2_eps(seq, t_imp)
        ref = reference_eps(V, scene)
    info["seconds"] = time.perf_counter() - t0
    keep = [
        c
        for c in (
            "sequence",
            "i",
            "t_s",
            "x_m",
            "y_m",
            "V_mps",
            "Vpost_mps",
            "eps",
            "beta",
            "n_contacts",
        )
        if c in imp.columns
    ]
    table = imp[keep].assign(eps_meas=meas, eps_ref=ref, err=meas - ref)
    return {
        "V_mps": V,
        "err": meas - ref,
        "eps_ref": ref,
        "info": info,
        "impacts": table,
        "raw": raw,
    }


def error_budget(
    scene: dict,
    *,
    rng,
    sources=None,
    V_bins=None,
    min_per_bin: int = MIN_PER_BIN,
    merge_s: float = MERGE_S,
    total: bool = True,
    detector: dict | None = None,
    keep_impacts: bool = False,
    progress=None,
) -> dict:
    """Error budget of the COR measurement the scene describes, source by source.

    For each declared source (or each of ``sources``) the scene is simulated with only
    that source on, the impacts are measured as the module docstring defines, and the
    errors of ε are summarised in V bins; then all the scene's sources together
    (``total``).

    Parameters
    ----------
    scene : dict
        Validated scene (:func:`bouncelab.scene.load_scene`).
    rng : numpy.random.Generator
        Source of randomness; each part gets its own child stream (the same whichever
        subset of sources is asked for).
    sources : sequence of str, optional
        Subset of the declared sources (default: all declared).
    V_bins : int or array_like, optional
        Number of logarithmic bins between ``[drop] v_min_mps`` and the first impact
        speed (default 6), or the bin edges in m/s.
    min_per_bin : int
        Bins with fewer values give NaN.
    merge_s : float
        Contacts closer than this (s) are one impact (see :func:`merge_close_contacts`).
    total : bool
        Also run all sources together.
    detector : dict, optional
        ``method`` and settings of :func:`acoustics.onset.detect_impacts` for the parts
        that detect onsets in a synthesised recording.
    keep_impacts : bool
        Also return each part's per-impact table (``impacts``: the simulation's
        ``sequence, i, t_s, x_m, y_m, V_mps, Vpost_mps, eps, beta`` and ``eps_meas,
        eps_ref, err``).
    progress : callable, optional
        Called as ``progress(name)`` after each part (the CLI's progress bar).

    Returns
    -------
    dict
        ``{"V_edges_mps": [...], "sources": {name: PART}, "total": PART or None,
        "quadrature_std": [...], "beta": β}`` where PART holds the lists of
        :func:`bin_errors` plus ``seconds`` (run time of the part) and ``info``
        (impact counts, merged contacts, missed/spurious detections, sub-step times).

    References
    ----------
    Seed paper Sec. 2.1 (error sources, relative error of ``1 − ε``), Eqs. (2), (9), (10).
    """
    if not isinstance(rng, np.random.Generator):
        raise ParameterError("rng: must be a numpy.random.Generator (np.random.default_rng(seed))")
    if not (isinstance(min_per_bin, int | np.integer) and min_per_bin >= 2):
        raise ParameterError(f"min_per_bin: must be an integer >= 2, got {min_per_bin!r}")
    if not (isinstance(merge_s, int | float) and math.isfinite(merge_s) and merge_s >= 0):
        raise ParameterError(f"merge_s: must be a finite time >= 0 s, got {merge_s!r}")
    if not isinstance(scene, dict):
        raise ParameterError(
            f"scene: must be the dict of bouncelab.scene.load_scene, got {type(scene).__name__}"
        )
    if "ball" not in scene:
        raise SceneError("the scene has no [ball] section: nothing to simulate")
    declared = declared_sources(scene)
    if sources is None:
        chosen = declared
    else:
        chosen = list(dict.fromkeys(sources))
        for s in chosen:
            if s not in SOURCES:
                raise ParameterError(f"unknown error source {s!r} (known: {', '.join(SOURCES)})")
            if s not in declared:
                raise ParameterError(
                    f"error source {s!r} is not declared by the scene "
                    f"(declared: {', '.join(declared) or 'none'})"
                )
    if (scene.get("drops") or {}).get("count") is not None:
        from acoustics.synth import simulation_scene

        scene = simulation_scene(scene)  # [drops] count sets [drop] count, as in synth
    edges = _valid_edges(V_bins, scene)
    reference_beta(scene)  # fail early on a scene without a usable beta
    streams = dict(zip((*SOURCES, "total"), rng.spawn(len(SOURCES) + 1), strict=True))

    result = {
        "V_edges_mps": edges.tolist(),
        "sources": {},
        "total": None,
        "beta": reference_beta(scene),
        "declared": declared,
    }
    parts = [*chosen, "total"] if total else list(chosen)
    for part in parts:
        run = _run_part(part, scene, streams[part], merge_s=merge_s, detector=dict(detector or {}))
        stats = bin_errors(run["V_mps"], run["err"], run["eps_ref"], edges, min_per_bin=min_per_bin)
        stats["seconds"] = run["info"]["seconds"]
        stats["info"] = run["info"]
        if part in ("roughness", "eccentricity"):
            # the paper's own measure (Fig. 6, Fig. 9): Eq. (1) on the centre-of-mass
            # velocities of every contact, about the perfect sphere's ε_n(V)
            raw = run["raw"]
            ref1 = reference_eps(raw["V_mps"].to_numpy(float), scene)
            eq1 = bin_errors(
                raw["V_mps"],
                raw["eps"].to_numpy(float) - ref1,
                ref1,
                edges,
                min_per_bin=min_per_bin,
            )
            stats["info"]["eq1_eps_std"] = eq1["eps_std"]
        if keep_impacts:
            stats["impacts"] = run["impacts"]
        if part == "total":
            stats["info"]["sources"] = declared
            result["total"] = stats
        else:
            result["sources"][part] = stats
        if progress is not None:
            progress(part)
    stds = np.array([result["sources"][s]["eps_std"] for s in chosen], dtype=float)
    if len(chosen):
        quad = np.sqrt(np.nansum(stds**2, axis=0))
        quad[np.all(np.isnan(stds), axis=0)] = math.nan
        result["quadrature_std"] = quad.tolist()
    else:
        result["quadrature_std"] = [math.nan] * (len(edges) - 1)
    return result
