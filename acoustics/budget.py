"""Error budget of a bouncing-ball COR measurement (seed paper Sec. 2.1 and 2.3).

The seed paper lists six sources of error of the COR measured from the sound of a
bouncing ball (Sec. 2.1): the uncertainty of the impact time picked from the sound,
the different locations of consecutive impacts, air drag, wear, surface roughness
and eccentricity. Its point is that an error that looks small against ε is large
against the inelasticity ``1 - ε``: σ = 5×10⁻³ is 20–50 % of ``1 - ε`` for a glass bead
with L/R̃ = 0.02 (Sec. 2.3.2).

:func:`error_budget` measures each source on its own by simulating the scene with only
that source switched on (all others ideal: a perfect sphere, no drag, no wear, every
impact at the same place, exact impact times) and analysing the result end to end,
then with all the scene's sources on together. :func:`recording_budget` estimates the
timing part of a *real* recording from the data alone and what is left for the ball.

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
:func:`recording_budget` relies on for real recordings.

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

from acoustics.onset import DetectorSettings, settings_from_options
from model.constants import G_MPS2  # gravitational acceleration used by Eq. (2)
from model.errors import FitError, ParameterError, SceneError

#: Names of the error sources, in the order the seed paper lists them (Sec. 2.1).
SOURCES = ("timing", "location", "air_drag", "wear", "roughness", "eccentricity")

# contacts closer than the detector's shortest resolved flight (2.5 ms) are one impact
MERGE_S = DetectorSettings().min_interval_s
MATCH_S = 0.5e-3  # 0.5 ms: a detected onset this close to a true arrival is that impact
MIN_PER_BIN = 5  # fewer values than this in a V bin give NaN statistics
N_BINS = 6  # default number of (logarithmic) V bins
N_NEIGHBOURS = 10  # running median of a recording's eps: 10 nearest impacts in V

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


def _log_edges(lo: float, hi: float, n: int) -> np.ndarray:
    return np.geomspace(lo, hi, n + 1)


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
    return _log_edges(lo, hi * 1.0001, n_bins)


def _valid_edges(V_bins, scene) -> np.ndarray:
    if V_bins is None:
        return default_V_edges(scene)
    if isinstance(V_bins, int | np.integer) and not isinstance(V_bins, bool):
        if not 1 <= V_bins <= 1000:
            raise ParameterError(f"V_bins: number of bins must be in 1..1000, got {V_bins}")
        return default_V_edges(scene, n_bins=int(V_bins))
    try:
        edges = np.asarray(V_bins, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"V_bins: must be a bin count or a list of edges, got {V_bins!r}"
        ) from None
    if (
        edges.ndim != 1
        or edges.size < 2
        or not np.all(np.isfinite(edges))
        or np.any(np.diff(edges) <= 0)
        or edges[0] < 0
    ):
        raise ParameterError(
            f"V_bins: edges must be >= 0, finite and strictly increasing (m/s), got {V_bins!r}"
        )
    return edges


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


# ------------------------------------------------------------------------- reports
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
    """Markdown report of :func:`error_budget`: one row per source and V bin."""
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


# ------------------------------------------------------------- real recordings (item 6)
def _robust_std(x) -> float:
    """1.4826 × median absolute deviation: the std of the Gaussian bulk of ``x``."""
    x = np.asarray(x, dtype=float)
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else math.nan


def _fit_power_law(V, eps):
    """Fit ``ε = 1 − δ V^η`` (δ >= 0, 0 <= η <= 3); returns (δ, η, ε_fit(V) callable)."""
    from scipy.optimize import least_squares

    one_m = np.clip(1.0 - eps, 1e-6, None)
    # start from the straight line in log-log (robust enough for a starting point)
    A = np.vstack([np.ones_like(V), np.log(V)]).T
    c, *_ = np.linalg.lstsq(A, np.log(one_m), rcond=None)
    x0 = np.array([math.exp(c[0]), float(np.clip(c[1], 0.01, 3.0))])

    def resid(p):
        return (1.0 - p[0] * V ** p[1]) - eps

    # 0 <= eta: the inelasticity of a viscoelastic ball grows with the impact speed
    # (Eq. (9): 1 - eps ~ V^(1/5)); a negative eta would let a few low-speed outliers
    # bend the law without bound at the low end
    bounds = ([0.0, 0.0], [np.inf, 3.0])
    fit = least_squares(resid, x0, bounds=bounds)
    # refit with a soft-L1 loss on the scale of the bulk: a few wild ε (a second ball,
    # a rattle) must not bend the law the others follow
    scale = max(_robust_std(resid(fit.x)), 1e-9)
    fit = least_squares(resid, fit.x, bounds=bounds, loss="soft_l1", f_scale=scale)
    delta, eta = (float(v) for v in fit.x)
    return delta, eta, (lambda v: 1.0 - delta * np.asarray(v, dtype=float) ** eta)


# flags of acoustics.sequence that make a row's ε untrustworthy ("eps>1", "clipped" and
# "end" are kept: ε > 1 is a legitimate measurement, "end" rows have no ε anyway)
_BAD_FLAGS = frozenset(("missed?", "double?", "unresolved", "isolated", "short"))
_BAD_FLIGHT = frozenset(("missed?", "double?"))  # the flight *before* the flagged impact


def _trusted_rows(table: pd.DataFrame) -> np.ndarray:
    """Rows whose ε uses no suspicious flight: own flag clean, next flight not suspicious."""
    flags = [set(str(f).split(";")) if isinstance(f, str) else set() for f in table["flag"]]
    own = np.array([not (f & _BAD_FLAGS) for f in flags], dtype=bool)
    nxt_bad = np.array([bool(f & _BAD_FLIGHT) for f in flags[1:]] + [False], dtype=bool)
    if "sequence" in table.columns:
        seq = table["sequence"].to_numpy()
        nxt_bad &= np.r_[seq[1:] == seq[:-1], False]
    return own & ~nxt_bad


def loo_running_median(V, eps, *, k: int = N_NEIGHBOURS) -> np.ndarray:
    """Median of the ``k`` impacts nearest in V order to each impact, the impact left out.

    Leaving the impact out makes its residual ``ε_i − m_i`` the sum of two independent
    parts: for Gaussian scatter σ its variance is ``σ² (1 + π/(2k))`` (the median of k
    values has variance ``π σ²/(2k)``), which :func:`recording_budget` divides out.
    At the ends of the V range the window shifts inwards to keep k neighbours.
    """
    V = np.asarray(V, dtype=float)
    eps = np.asarray(eps, dtype=float)
    n = V.size
    order = np.argsort(V, kind="stable")
    e = eps[order]
    out_sorted = np.empty(n)
    h = k // 2
    for j in range(n):
        lo = min(max(j - h, 0), max(n - 1 - k, 0))
        idx = [m for m in range(lo, min(lo + k + 1, n)) if m != j][:k]
        out_sorted[j] = np.median(e[idx])
    out = np.empty(n)
    out[order] = out_sorted
    return out


def recording_budget(
    table: pd.DataFrame, *, V_bins=4, min_per_bin: int = MIN_PER_BIN, smooth: str = "median"
) -> dict:
    """Timing part of the COR scatter of a real recording, estimated from the data alone.

    Two numbers per V bin and overall:

    * ``eps_pick_std``: the onset-pick uncertainty propagated to ε, the RMS of the
      analysed table's ``eps_err`` column (from ``tau_err_s`` of the three impacts);
    * ``eps_resid_std``: the RMS residual of ε about a smooth ε(V): by default
      (``smooth="median"``) the leave-one-out running median of the ``N_NEIGHBOURS``
      impacts nearest in V (:func:`loo_running_median`; no functional form assumed,
      robust to outliers, variance corrected by ``1 + π/(2k)``), or
      (``smooth="power"``) a fitted law ``ε(V) = 1 − δ V^η`` (least squares refitted with
      a soft-L1 loss on the scale of the bulk; corrected for the two fitted parameters).
      It holds the timing scatter *and* the ball's own. ``eps_resid_robust_std``
      (1.4826 × MAD) is the same for the bulk of the data; when it is far below the RMS,
      a few outliers dominate and the verdict says so.

    Flagged rows whose ε uses a suspicious flight (``missed?``, ``double?`` on the impact
    or on the next one, ``unresolved``, ``isolated``, ``short``) are left out; ``eps>1``
    and ``clipped`` rows are kept (ε > 1 is a legitimate measurement).

    What is left for the particle is the quadrature difference
    ``particle_std = sqrt(eps_resid_std² − eps_pick_std²)``, with the uncertainty that
    follows from the standard error ``eps_resid_std / sqrt(2 (n − 1))`` of a standard
    deviation (Gaussian approximation; ALD-tailed data make it optimistic). When the
    difference is not positive at two of its standard errors, the timing part explains
    all of the scatter (``timing_explains_all``) and ``particle_upper`` (≈ 95 %) is the
    bound left for the particle (if ``eps_pick_std`` exceeds the scatter significantly, the
    propagated pick error over-estimates the timing error and the bound is the scatter's
    own, ``eps_resid_std + 2 se``).

    Parameters
    ----------
    table : pandas.DataFrame
        Output of :func:`acoustics.pipeline.analyse_recording` (columns ``V_mps, eps,
        eps_err`` and optionally ``flag``); flagged rows and rows without ε are ignored.
    V_bins : int or array_like
        Number of logarithmic bins over the measured V range, or edges (m/s).

    Returns
    -------
    dict
        ``V_mps``, ``n``, ``eps_pick_std``, ``eps_resid_std``, ``eps_resid_std_err``,
        ``eps_resid_robust_std``, ``particle_std``, ``particle_std_err``, ``particle_upper``,
        ``timing_explains_all``, ``rel_err_1m_eps_pick``, ``rel_err_1m_eps_resid`` (lists
        per bin), ``overall`` (the same as scalars over all impacts), ``fit``
        (``delta``, ``eta``), ``verdict`` (one sentence).

    References
    ----------
    Seed paper Eq. (2), Sec. 2.1; ⟨ε⟩ = 1 − δ V^η as in the paper's calibration.
    """
    if not isinstance(table, pd.DataFrame):
        raise ParameterError("table: must be a pandas DataFrame (the analysed impact table)")
    missing = [c for c in ("V_mps", "eps", "eps_err") if c not in table.columns]
    if missing:
        raise ParameterError(
            f"table: missing column(s) {', '.join(missing)} (give the output of bouncelab analyse)"
        )
    V = pd.to_numeric(table["V_mps"], errors="coerce").to_numpy(float)
    eps = pd.to_numeric(table["eps"], errors="coerce").to_numpy(float)
    eps_err = pd.to_numeric(table["eps_err"], errors="coerce").to_numpy(float)
    ok = np.isfinite(V) & np.isfinite(eps) & np.isfinite(eps_err) & (V > 0) & (eps_err >= 0)
    if "flag" in table.columns:
        ok &= _trusted_rows(table)
    V, eps, eps_err = V[ok], eps[ok], eps_err[ok]
    n_all = V.size
    if n_all < max(min_per_bin, 5):
        raise FitError(
            f"only {n_all} usable impacts with ε (unflagged, finite); need at least "
            f"{max(min_per_bin, 5)} for a timing budget"
        )
    delta, eta, law = _fit_power_law(V, eps)
    if smooth == "power":
        smooth_eps = law(V)
        dof = n_all / (n_all - 2.0)  # two fitted parameters
    elif smooth == "median":
        k = min(N_NEIGHBOURS, n_all - 1)
        smooth_eps = loo_running_median(V, eps, k=k)
        dof = 1.0 / (1.0 + math.pi / (2.0 * k))  # leave-one-out median residual
    else:
        raise ParameterError(f"smooth: must be 'median' or 'power', got {smooth!r}")
    resid = eps - smooth_eps
    if isinstance(V_bins, int | np.integer) and not isinstance(V_bins, bool):
        if not 1 <= V_bins <= 100:
            raise ParameterError(f"V_bins: number of bins must be in 1..100, got {V_bins}")
        edges = _log_edges(V.min(), V.max() * 1.0001, int(V_bins))
    else:
        edges = _valid_edges(V_bins, {})

    def summary(sel):
        n = int(sel.sum())
        nan = dict.fromkeys(
            (
                "eps_pick_std",
                "eps_resid_std",
                "eps_resid_std_err",
                "eps_resid_robust_std",
                "particle_std",
                "particle_std_err",
                "particle_upper",
                "rel_err_1m_eps_pick",
                "rel_err_1m_eps_resid",
            ),
            math.nan,
        )
        if n < min_per_bin:
            return {"n": n, **nan, "timing_explains_all": None}
        pick = float(np.sqrt(np.mean(eps_err[sel] ** 2)))
        res = float(np.sqrt(np.mean(resid[sel] ** 2) * dof))
        res_se = res / math.sqrt(2.0 * (n - 1))
        diff = res**2 - pick**2
        diff_se = 2.0 * res * res_se
        explains = bool(diff < 2.0 * diff_se)
        if diff > 0:
            part = math.sqrt(diff)
            part_se = diff_se / (2.0 * part)
        else:
            part, part_se = 0.0, math.nan
        # ≈95 % bound on the particle's part; when the propagated pick error alone exceeds
        # the observed scatter (eps_err over-estimates), only the scatter itself bounds it
        hi = diff + 2.0 * diff_se
        upper = math.sqrt(hi) if hi > 0 else res + 2.0 * res_se
        one_m = float(np.mean(1.0 - smooth_eps[sel]))
        return {
            "n": n,
            "eps_pick_std": pick,
            "eps_resid_std": res,
            "eps_resid_std_err": res_se,
            "eps_resid_robust_std": _robust_std(resid[sel]),
            "particle_std": part,
            "particle_std_err": part_se,
            "particle_upper": upper,
            "timing_explains_all": explains,
            "rel_err_1m_eps_pick": pick / one_m if one_m > 0 else math.nan,
            "rel_err_1m_eps_resid": res / one_m if one_m > 0 else math.nan,
        }

    which = np.searchsorted(edges, V, side="right") - 1
    per_bin = [summary(which == b) for b in range(len(edges) - 1)]
    out = {"V_mps": [float(math.sqrt(edges[b] * edges[b + 1])) for b in range(len(edges) - 1)]}
    for k in per_bin[0]:
        out[k] = [p[k] for p in per_bin]
    overall = summary(np.ones(n_all, dtype=bool))
    out["overall"] = overall
    out["fit"] = {
        "form": "1 - delta*V**eta",
        "delta": delta,
        "eta": eta,
        "V_range_mps": [float(V.min()), float(V.max())],
    }
    out["smooth"] = smooth
    order = np.argsort(V)
    out["smooth_curve"] = {"V_mps": V[order].tolist(), "eps": smooth_eps[order].tolist()}
    out["n_used"] = n_all
    out["n_rows"] = int(len(table))
    ratio = overall["eps_pick_std"] / overall["eps_resid_std"] if overall["eps_resid_std"] else 0
    if overall["timing_explains_all"]:
        out["verdict"] = (
            f"the onset-pick uncertainty (std {overall['eps_pick_std']:.2e}) explains all of the "
            f"scatter of ε about the smooth law (std {overall['eps_resid_std']:.2e}): the "
            f"particle's own scatter is below {overall['particle_upper']:.2e} (≈95 %)"
        )
    else:
        out["verdict"] = (
            f"timing explains {100 * ratio**2:.2g} % of the variance of ε about the smooth law "
            f"(pick std {overall['eps_pick_std']:.2e} of residual std "
            f"{overall['eps_resid_std']:.2e}); left for the particle: std "
            f"{overall['particle_std']:.2e} ± {overall['particle_std_err']:.1e}"
        )
    rob = overall["eps_resid_robust_std"]
    if rob < 0.5 * overall["eps_resid_std"]:
        out["verdict"] += (
            f"; the residual std is dominated by a few outliers (the bulk's "
            f"robust std is {rob:.2e}: check the flagged and the extreme ε)"
        )
    return out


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
    """Markdown report of :func:`recording_budget`."""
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
