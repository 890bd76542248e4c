"""Physics-guided second pass: follow each drop where the next bounce must be.

The first pass (:mod:`acoustics.onset`) triggers on a jump of power or of a predictor's
error over the *whole* recording, so its thresholds must keep the false alarms of hours
of sound low; a late bounce that arrives inside the ring-down of the previous one can be
far above the noise and still below them. Once a drop's chain of impacts is known
(:func:`acoustics.sequence.track_sequences`), the next impact is expected near

    tau_pred = tau_i + eps_hat * dtau_i,

with ``eps_hat`` the median of the chain's last five flight ratios and its scatter the
robust (MAD) scatter ``s`` of the chain's last twenty log-ratios (at least 0.01); the
window is ``tau_pred +- 3 s eps_hat dtau_i`` (at least 0.5 ms, at most 0.3 of the
flight). :func:`walk_chains` walks each chain forward from its start: a first-pass
detection in the window around the prediction is the next impact (the one nearest the
prediction, or an earlier clipped one in the window at least half as loud up to 15 ms and
0.3 flights before it: a clipped impact is detected again where the waveform leaves the
clip, and that later detection may lie nearer); otherwise the
window is searched again by :class:`WindowSearch`, a test whose threshold comes from
the local background itself.

The test (:meth:`WindowSearch.__call__`): an AR model (order up to ``lpc_order``) is
fitted on the high-passed signal between the previous impact (+1 ms) and the window, the
*ring-down of the previous impacts plus the noise* as it is just before the window; its
one-step prediction error ``e`` is white with power ``s^2`` while only that background
goes on (a sum of damped modes is linearly predictable; the noise is the innovation),
and a new onset is not predictable. ``s^2`` is the median of ``e^2`` over the fit and the
window divided by 0.4549 (the median of chi^2 with one degree of freedom: robust to the
onset inside the window). The statistic is the largest sum of ``e^2 / s^2`` over
``m`` = 0.25 ms in the window, chi^2 with ``m`` degrees of freedom under the background
alone; its false-alarm probability is ``P = min(1, N chi2.sf(S, m))`` with ``N`` the
number of disjoint 0.25 ms positions in the window (Bonferroni). An impact is accepted
when ``P <= guided_pfa`` (default 1e-3) and is timed by the detector's own sub-sample
picker (:meth:`acoustics.onset.BlockDetector.pick`), so its ``tau_err_s`` is made the
same way as the first pass's. Everything is relative to the measured background: the
result does not depend on the recording's level.

A guided impact is faint by construction, and its sample-level pick (the first
significant 0.25 ms, then the AIC change point of ``e``) is where it *emerges* from the
background, which for a faint or soft onset is later than where it starts. With
``onset_error`` that error is measured on each onset (``tau_err_onset_s``): the pick's
move when the onset stage is re-run at twice the background power
(``N_ONSET_REPLICATES`` block-bootstrap resamples of the fit stretch's own prediction
error added; SIMEX with the linear extrapolant: the move less its standard error is the
bias, half the replicates' variance the scatter); and ``tau_alt_onset_s``, the
disagreement with an independent picker on the same samples (the AIC change point of
the band-passed signal itself from 1 ms before the pick to 0.5 ms after it).
:mod:`acoustics.pipeline` adds both to ``tau_err_s`` when asked (analyse option
``faint_onset_error``, off by default). Nothing in it is fitted to a recording.
Measured (benchmarks/REPORT.md, issue 10, re-run in session 4 on the code of that day):
on the stress generator (20 files, 703 guided picks) coverage of +-1 / +-2 sigma and RMS
z go from 0.57 / 0.75 / 5.24 to 0.81 / 0.92 / 1.78; on the real recordings the faint
picks' RMS z about a smooth eps(V) goes from 2.89 / 1.72 / 7.46 to 0.90 / 0.62 / 3.09
(below 1 on two files: over-stated there, where the ball's own scatter should make it
>= 1), hence off by default.

With ``repick_error`` the whole pick is made again (:meth:`WindowSearch._repicks`,
``tau_repick_move_s`` and ``tau_repick_var_s2``): ``N_REPICK`` copies of the window with a
realisation of the background added (white innovations at the test's background error
power through the AR model's synthesis filter: the background's spectrum and level), each
picked from scratch, the sample-level stage then the sub-sample picker; the mean and the
variance of the re-picks' moves. :mod:`acoustics.pipeline` adds them to ``tau_err_s`` when
asked (analyse option ``faint_repick_error``, off by default;
:func:`acoustics.pipeline._with_repick_error` says what it estimates).

A window that holds nothing (no first-pass detection, no hit of the test) is searched
again ``WIDEN`` (2) times as wide, at most ``WIDE_MAX`` (0.45) of the predicted flight
on either side: the scatter of a few flight ratios, the drift of eps along a drop and a
late pick can put the bounce beyond 3 sigma. A hit of the test there needs
``WIDE_PFA`` x ``guided_pfa`` (0.1 x; more positions, and the prediction is against it).

A window where the detector's band (``highpass_Hz``) holds nothing is tested again in a
second band, high-passed at ``LOW_BAND_HZ`` (80 Hz: above mains hum, whose harmonics the
AR model predicts), for impacts that ring below the 1 kHz high-pass (a basketball, a
floor); each band is one test at ``guided_pfa``, so a window's false-alarm probability is
at most twice it (2.2 times with the widened window). A mode below 1 kHz emerges from
the background over a part of its period, not within 0.5 ms: the low band's test also
sums over 1 ms (``LOW_SCALES_S``, Bonferroni over the three lengths), and its pick looks
for the AIC change point from ``BACK_LOW_S`` (2 ms) before the first significant 0.25 ms
instead of 0.25 ms.

When the detector's own high-pass is below 1 kHz (``adaptive_highpass`` lowered it: the
impacts are not heard above 1 kHz), the test of each window is that of
:mod:`acoustics.lowfreq` instead: the same test on the band low-passed and reduced to 64
times the high-pass (at 48 kHz a 120 Hz ring with a smooth rise is predicted to the noise
by the full-rate model), timed there by the onset model fitted with the tail, and the
narrowest window is 1/16 of the high-pass period instead of 0.5 ms.

Where neither band's test fires, the window is searched by a matched filter
(:mod:`acoustics.matched`): a template learned from the chain's own loud impacts (the
most isolated ``TEMPLATE_N`` of its first ``TEMPLATE_FROM`` first-pass detections, at
least ``TEMPLATE_ISOLATION_DB`` above their lead-in, aligned on their sub-sample picks
and averaged; in the widest band tested, learned once per chain when first needed,
:meth:`WindowSearch.begin_chain`) is whitened by the window's AR prediction-error filter
and correlated with the window's prediction error over ``MF_LENGTHS_S`` (1, 2, 3 ms). A
soft onset spread over a millisecond on modes below 1 kHz, in a noise the AR model
cannot predict, is diluted among the chi^2 sums' ``m`` degrees of freedom (48 at 48 kHz
for 1 ms) but not in a correlation with its own waveform. The statistic is the
normalised correlation, Student's t under a white Gaussian background, divided by the
square root of its mean square over the lead-in's positions (the background's own
inflation of it, never below 1); one-sided, Bonferroni over the positions (from the end
of the AR fit, where a late prediction puts the onset, to the window's end) and the
template lengths, accepted at ``MF_PFA`` x ``guided_pfa``. So a
window's false-alarm probability is at most 3 x ``guided_pfa`` (3.3 x with the widened
window). A hit says where the impact is; its sample-level pick is the template's best
start and its time ``tau_s`` comes from the detector's sub-sample picker around it, as
for the other guided picks (``faint``, ``pfa`` the matched filter's). The same
template also re-picks the weak hits of the AR tests (pfa above ``REPICK_PFA`` x
``guided_pfa``; a clear onset keeps the first pass's convention): where it is
significant (at ``guided_pfa``) from ``REPICK_BACK_S`` (2 ms) before the AR pick to
0.25 ms after it, its best start is the sample-level pick (the prediction error of a
soft onset emerges from the background later than the wave arrives; measured on the
stress set, seed 1: of 990 guided AR hits at pfa 1e-30-1e-3, 516 re-picked, 99.2 %
instead of 93.7 % within 1 ms of the truth; a re-pick of every AR hit also moved the
real recordings' strong faint picks by up to 1.3 ms, benchmarks/REPORT.md "Issue 9,
round 3").

When the window of the next bounce holds nothing, the bounce may not have been heard at
all: the window of the bounce after it (``tau_i + dtau_i (eps + eps^2)``, twice as wide)
is searched, in the first pass's detections and by the test (``MAX_SKIP`` = 1 such
bounce). A hit there needs ``SKIP_PFA`` x ``guided_pfa`` (the drop may have ended), must
lie inside its window, and the flights it implies must shrink (eps < 1); the unheard
bounce is placed where the flight ratio ``eps_hat`` puts it in the gap.

Where the walk would end there (neither window holds anything, no skip hit, no later
first-pass detection in the tracker's chain), it goes on tentatively (:func:`_tentative`,
a sequential test over a few predicted windows: track-before-detect). The window of the
next bounce is searched for its best candidate however weak (:meth:`WindowSearch.best`:
every test of the window without its threshold, the candidate of least false-alarm
probability, and the window's own ``p_k``, Bonferroni over its tests); the bounce after
it is predicted from that candidate and its window searched so, up to ``TBD_STEPS`` (3)
windows. Each candidate must hold some evidence (``p_k < 1``), lie in its window (to the
test's reach, 0.25 ms beyond it), be new, and shorten the flight (eps < 1). After window
``k`` the candidates are kept if the tail probability of Fisher's ``-2 sum ln p_k``
(chi^2 with ``2 k`` degrees of freedom for independent uniform p-values; the windows'
are conservative) is at most ``TBD_PFA x guided_pfa / TBD_STEPS``: a chain end followed
by background alone is continued falsely at most at ``TBD_PFA x guided_pfa`` (1e-3).
Kept candidates are ``faint`` impacts with their own test's ``pfa`` (above
``guided_pfa`` where a window alone did not suffice); a candidate at a first-pass
detection is that detection. A weak bounce where the walk stopped (a window p of
1e-3-0.3) with louder ones after it is so kept, with them. Measured on the stress sets
(benchmarks/REPORT.md, "Issue 9: a tentative continuation at a chain's end"; with the
ring-down test of :mod:`acoustics.ringdown` on the candidates too): misses at >= 10 dB 138
-> 115 (seed 1) and 160 -> 128 (seed 2), false chain members unchanged; the real
recordings unchanged.

The walk of a chain stops when the predicted flight is shorter than the detector
resolves (``min_interval_s``) or when neither window holds anything, no later
first-pass detection is in the tracker's chain and the tentative continuation keeps
nothing. Detections that are not at a predicted time (clicks, speech, handling, bursts)
are skipped: they never end a chain. Walking also joins the pieces of a drop that the
tracker split at a missed impact.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numba
import numpy as np
from scipy import signal, special

from acoustics import lowfreq, matched, onset
from acoustics.characteristic import sos_filter
from acoustics.refine import PRE_RING_GUIDED
from acoustics.sequence import FIRST_ARRIVAL_FRAC, FIRST_ARRIVAL_S

__all__ = ["walk_chains", "renumber_in_time", "WindowSearch", "first_pass_pfa", "GUIDED_COLUMNS"]

GUIDED_COLUMNS = ("pfa", "faint")
TRIM = 0.9  # the background's error power: mean of the lowest 90 % of e^2 ...
_TRIM_MEAN = float(special.chdtr(3, special.chdtri(1, 1 - TRIM)) / TRIM)  # ... of chi^2_1: 0.623
MIN_CHAIN = 4  # impacts of a tracked chain before it is walked (two eps)
SCALES_S = (2.5e-4, 5e-4)  # the test sums e^2 over 0.25 ms (a sharp onset) or 0.5 ms (a soft one)
LOW_SCALES_S = (2.5e-4, 5e-4, 1e-3)  # in the low band also 1 ms: a mode below 1 kHz
# shows its onset within about half a period (0.5-6 ms at 80 Hz-1 kHz), not 0.5 ms
PICK_SCALE_S = 2.5e-4  # the onset pick's scale (the first significant 0.25 ms)
LAG_S = 2.5e-4  # ... starting up to 0.25 ms after the window (a soft onset is heard later)
ONSET_PFA = 1e-3  # the first 0.25 ms this significant is where the pick is made
WINDOW_SIGMA = 3.0  # half-width of the search window in units of the predicted scatter
MIN_HALF_S = 5e-4  # ... at least 0.5 ms (a search's min_half_s where its picks scatter more)
BACK_LOW_S = 2e-3  # the low band's pick looks 2 ms back from its first significant 0.25 ms
# (a mode of 80 Hz-1 kHz emerges from the background over a part of its period)
LOW_BAND_HZ = 80.0  # second band of the test: impacts ringing below the 1 kHz high-pass
MAX_SKIP = 1  # bounces in a row not heard at all before the walk of a chain gives up ...
N_ONSET_REPLICATES = 8  # re-picks of a guided onset at twice the background power (its error)
ONSET_SEED = 9  # their random streams: (ONSET_SEED, the pick's sample index)
N_REPICK = 16  # parametric re-picks of a guided pick from scratch, at twice the background
REPICK_SEED = 10  # power (its timing error); random streams (REPICK_SEED, the pick's sample)
WIDEN = 2.0  # a window that holds nothing is searched again this many times as wide ...
WIDE_MAX = 0.45  # ... up to this fraction of the predicted flight on either side, where a
WIDE_PFA = 0.1  # hit needs 0.1 guided_pfa (more positions, less prior that it is there)
SKIP_PFA = 0.1  # ... across which a hit needs 0.1 guided_pfa, inside its window (it may have ended)
TBD_STEPS = 3  # where the walk would end, up to 3 windows are searched on tentatively ...
TBD_PFA = 1.0  # ... and their candidates kept where their evidence together reaches
# TBD_PFA x guided_pfa (Fisher's method, Bonferroni over the 3 looks): the rate of a chain
# end on background alone continued falsely
MF_LENGTHS_S = (1e-3, 2e-3, 3e-3)  # matched-filter template lengths (a mode below 1 kHz
# needs a part of its period; the window's prediction error is read 3.25 ms past its end)
REPICK_PFA = 1e-27  # an AR hit weaker than 1e-27 guided_pfa (1e-30 at the default) is
# re-picked from the template's start (a clear onset keeps the first pass's convention) ...
REPICK_BACK_S = 2e-3  # ... if the template is significant up to 2 ms before its pick
MF_INSIDE_Z = 3.0  # a matched hit is rejected where the window's samples fall this many
# sigma short of an impact at its start
MF_PFA = 1.0  # the matched filter is one more test of a window, at MF_PFA x guided_pfa
TEMPLATE_FROM = 8  # the template is learned from the chain's first 8 detections (loud,
# long flights: isolated) ...
TEMPLATE_N = 4  # ... averaging the 4 most isolated ...
TEMPLATE_ISOLATION_DB = 30.0  # ... whose peak is at least 30 dB above their lead-in
TEMPLATE_LEAD_S = 5e-3  # the lead-in (the previous ring-down plus the noise) measured
TEMPLATE_WARM_S = 0.02  # the band filter's warm-up before a template impact's lead-in


def first_pass_pfa(trigger_ratio: np.ndarray, n_samples: int) -> np.ndarray:
    """False-alarm probability of one first-pass trigger test (white Gaussian background).

    The energy trigger compares the mean power of ``n_samples`` (the forward window)
    with the background's; under the background alone their ratio is chi^2_n / n.
    """
    r = np.asarray(trigger_ratio, dtype=float)
    with np.errstate(invalid="ignore"):
        return special.chdtrc(n_samples, n_samples * np.maximum(r, 0.0))


def _predict(times: list, resolve_s: float, min_half_s: float = MIN_HALF_S):
    """``(tau_pred, half_window_s, flight_pred_s, eps_hat)`` of the next impact, or None.

    ``min_half_s``: the narrowest half-window (the timing scatter of the picks).

    Plain Python on at most 12 times (called once per step of a walk: numpy's per-call
    cost would dominate).
    """
    tt = [float(v) for v in times[-12:]]  # (numpy scalars: the same values, slower)
    d = [b - a for a, b in zip(tt[:-1], tt[1:], strict=True)]
    if min(d, default=1.0) <= 0.0:
        return None  # unheard bounces piled up at one time (_unheard's 50): no prediction
    lr = [math.log(b / a) for a, b in zip(d[:-1], d[1:], strict=True)]
    if not lr:
        return None
    eps_hat = math.exp(_median(lr[-5:]))
    tail = lr[-20:]
    if len(tail) >= 3:
        med = _median(tail)
        sig = 1.4826 * _median([abs(v - med) for v in tail])
    else:
        sig = 0.05
    sig = max(sig, 0.01)
    flight = eps_hat * d[-1]
    if flight < resolve_s:
        return None
    half = min(max(WINDOW_SIGMA * sig * flight, min_half_s), 0.3 * flight)
    return times[-1] + flight, half, flight, eps_hat


def _median(v: list) -> float:
    """``statistics.median`` of a short list of floats (the same value, less overhead)."""
    v = sorted(v)
    i = len(v) // 2
    return v[i] if len(v) % 2 else (v[i - 1] + v[i]) / 2


def walk_chains(
    tau_s: np.ndarray,
    labels: np.ndarray,
    search: Callable | None,
    *,
    resolve_s: float,
    amplitude: np.ndarray | None = None,
    clipped: np.ndarray | None = None,
) -> tuple[np.ndarray, list]:
    """Walk every tracked chain forward; new sequence labels and the impacts found anew.

    Parameters
    ----------
    tau_s : ndarray
        First-pass detection times (sorted), s.
    labels : ndarray of int
        :func:`acoustics.sequence.track_sequences` labels of the detections.
    search : callable or None
        ``search(lo_s, hi_s, prev_s)`` -> dict with ``tau_s`` (and the detector's
        columns) of an impact found in ``[lo_s, hi_s]``, or None; None: only first-pass
        detections are followed.
    resolve_s : float
        Shortest flight the detector resolves: the walk stops below it.
    amplitude, clipped : ndarray, optional
        Peak amplitudes of the detections and whether each one clipped. Both given, a
        first-pass detection the walk takes gives way to an earlier unused clipped one in
        the same window at least ``FIRST_ARRIVAL_FRAC`` as loud up to
        ``FIRST_ARRIVAL_S`` and 0.3 predicted flights before it: a clipped impact is
        detected again where the waveform leaves the clip, and that later detection may
        lie nearer the predicted time. (Not any earlier detection, as the tracker's
        first-arrival rule: a click a few ms before an impact would replace it.)
        ``amplitude`` given, the walk back from a chain's start takes only detections at
        least ``FIRST_ARRIVAL_FRAC`` as loud as its first member (earlier bounces are
        faster, so louder).

    Returns
    -------
    labels : ndarray of int
        Sequence label per first-pass detection, then per new impact (in the order of
        ``found``); -1 for detections inside a walked drop but not in it.
    found : list of dict
        The impacts found by ``search``, in the order of the walk.
    """
    t = np.asarray(tau_s, dtype=float)
    lab = np.asarray(labels, dtype=np.int64)
    used = np.zeros(t.size, dtype=bool)
    no_used = np.zeros(t.size, dtype=bool)
    found: list = []
    chains: list = []  # per chain: list of (time, ("d", index) | ("n", index into found))
    starts = []
    for k in np.unique(lab[lab >= 0]):
        m = np.flatnonzero(lab == k)
        if m.size >= MIN_CHAIN:
            starts.append(m)
    starts.sort(key=lambda m: t[m[0]])
    for m in starts:
        if used[m[0]]:
            continue
        members = [(t[j], ("d", int(j))) for j in m[:3]]
        rest = [int(j) for j in m[3:]]
        rest_a = np.asarray(rest, dtype=np.int64)
        used[m[:3]] = True
        _walk_back(t, used, members, [t[j] for j in m], amplitude)
        if hasattr(search, "begin_chain"):
            search.begin_chain(np.sort([c[0] for c in members] + [t[j] for j in rest]))
        times = [c[0] for c in members]  # the members and the unheard bounces between them
        while True:
            pr = _predict(times, resolve_s, getattr(search, "min_half_s", MIN_HALF_S))
            if pr is None:
                break
            tp, half, flight, eps_hat = pr
            step, hit = None, None
            # the predicted window, then (nothing there) one WIDEN times as wide: the
            # chain's scatter of few ratios, its eps trend and a late pick can put the
            # bounce outside 3 sigma
            widths = [half]
            if min(WIDEN * half, WIDE_MAX * flight) > half:
                widths.append(min(WIDEN * half, WIDE_MAX * flight))
            for h in widths:
                step = _next_member(t, used, tp, h)
                win_lo = tp - h
                if step is not None or search is None:
                    break
                hit = _new_hit(search, tp, h, times[-1], resolve_s, found)
                if hit is not None and h > half and hit.get("pfa", 0.0) > WIDE_PFA * _pfa(search):
                    hit = None  # outside the predicted window: stronger evidence
                if hit is None:
                    continue
                near = _next_member(t, no_used, hit["tau_s"], resolve_s / 2)
                if near is None:
                    break  # a new impact
                hit = None
                if not used[near]:  # the test re-found a first-pass detection
                    step = near
                    break
            if hit is not None:
                found.append(hit)
                members.append((hit["tau_s"], ("n", len(found) - 1)))
                times.append(hit["tau_s"])
                continue
            skip, added = 0, False
            later = _first_later(rest_a, used, t, float(times[-1]))  # [j] or []
            while step is None and not added and skip < MAX_SKIP:
                # a bounce not heard at all: the one after it, with a wider window, in
                # the first pass's detections and then by the test (prev: the last heard)
                skip += 1
                tp2 = times[-1] + flight * sum(eps_hat**q for q in range(skip + 1))
                half2 = (skip + 1) * half
                step = _next_member(t, used, tp2, half2)
                win_lo = tp2 - half2
                if step is None and later and t[later[0]] < tp2 - half2:
                    break  # the tracker's chain goes on before this window
                if step is None and search is not None:
                    hit = _new_hit(search, tp2, half2, times[-1], resolve_s, found)
                    if hit is not None and (
                        hit.get("pfa", 0.0) > SKIP_PFA * _pfa(search)
                        or abs(hit["tau_s"] - tp2) > half2
                        or _gap_eps(times, hit["tau_s"], eps_hat, skip) >= 1.0
                    ):
                        hit = None  # after a gap the drop may have ended: stronger evidence
                    near = (
                        None
                        if hit is None
                        else _next_member(t, no_used, hit["tau_s"], resolve_s / 2)
                    )
                    if hit is not None and near is None:
                        found.append(hit)
                        members.append((hit["tau_s"], ("n", len(found) - 1)))
                        times.extend(_unheard(times[-1], flight, eps_hat, hit["tau_s"]))
                        times.append(hit["tau_s"])
                        added = True
            if added:
                continue  # found by the test after the unheard bounces
            if step is None:
                # the tracker's chain goes on where the prediction did not look (its own
                # member: the tracker's first-arrival rule was applied there)
                if not later:
                    # the walk would end here: the bounces that only several windows'
                    # evidence together shows
                    more = _tentative(search, times, t, used, no_used, found, resolve_s)
                    if not more:
                        break
                    for tau, j, hit in more:
                        if hit is None:
                            used[j] = True
                            members.append((tau, ("d", j)))
                        else:
                            found.append(hit)
                            members.append((tau, ("n", len(found) - 1)))
                        times.append(tau)
                    continue
                step = later[0]
            elif amplitude is not None and clipped is not None:
                lo_s = max(win_lo, t[step] - 0.3 * flight)
                step = _first_arrival(t, amplitude, clipped, used, step, lo_s)
            used[step] = True
            members.append((t[step], ("d", int(step))))
            times.extend(_unheard(times[-1], flight, eps_hat, t[step]))
            times.append(t[step])
        chains.append(members)
    out_det = np.full(t.size, -1, dtype=np.int64)
    out_new = np.full(len(found), -1, dtype=np.int64)
    spans = [(c[0][0], c[-1][0]) for c in chains]
    for q, c in enumerate(chains):
        for _, (kind, j) in c:
            (out_det if kind == "d" else out_new)[j] = q
    nq = len(chains)
    off = nq
    for j in np.flatnonzero(out_det < 0):
        if any(lo <= t[j] <= hi for lo, hi in spans):
            continue  # inside a drop but not in it: rejected
        if lab[j] >= 0:
            out_det[j] = off + lab[j]
    all_lab = np.concatenate([out_det, out_new])
    all_t = np.concatenate([t, [f["tau_s"] for f in found]])
    return renumber_in_time(all_lab, all_t), found


def renumber_in_time(labels: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
    """Sequence labels (-1: none) renumbered 0, 1, ... in the time order of each
    sequence's first impact (ties: the lower old label first); ``labels`` is changed in
    place and returned.

    Examples
    --------
    >>> import numpy as np
    >>> renumber_in_time(np.array([5, -1, 2, 5, 2]), np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    array([ 0, -1,  1,  0,  1])
    """
    ok = labels >= 0
    if ok.any():
        uniq, inv = np.unique(labels[ok], return_inverse=True)
        first = np.full(uniq.size, np.inf)
        np.minimum.at(first, inv, tau_s[ok])  # each sequence's first time
        rank = np.empty(uniq.size, dtype=labels.dtype)
        rank[np.argsort(first, kind="stable")] = np.arange(uniq.size)
        labels[ok] = rank[inv]
    return labels


def _tentative(search, times, t, used, no_used, found, resolve_s) -> list:
    """The bounces after the end of a walk that only their windows' evidence combined shows.

    A sequential test (track-before-detect over a few predicted windows). From ``times``
    (the chain so far), up to ``TBD_STEPS`` windows are searched in turn, each predicted
    by :func:`_predict` from the chain and the candidates before it (the stop rule
    holds: a flight below ``resolve_s`` ends it). The window's best candidate however weak
    (``search.best``: ``p_k``, the window's false-alarm probability) must hold some
    evidence (``p_k < 1``: a candidate no better than chance in its window, after the
    correction for its positions and tests, says nothing of where the bounce is), must
    lie in its window (to the test's reach, ``LAG_S`` beyond either side), must be new (no hit
    within ``resolve_s`` found already, no used first-pass detection within ``resolve_s /
    2``; an unused one there is taken instead) and its flight must be shorter than the
    one before (eps < 1); otherwise the chain ends as before. After window ``k`` the
    candidates so far are accepted if Fisher's statistic ``X_k = -2 sum_k ln p_k`` has a
    chi^2 (``2 k`` degrees of freedom) tail probability at most ``alpha / TBD_STEPS``,
    ``alpha = TBD_PFA x pfa``: for independent uniform ``p_k`` that is its distribution,
    and the windows' ``p_k`` (Bonferroni over positions and tests) are conservative,
    which only makes ``X_k`` smaller. So under the background alone after a chain's end
    the continuation adds a bounce with probability at most ``alpha`` (Bonferroni over
    the ``TBD_STEPS`` looks).

    Returns
    -------
    list of (tau_s, j, hit)
        The accepted bounces in time order: a first-pass detection ``j`` (``hit`` None)
        or a new impact ``hit`` (``j`` -1; ``faint``, its ``pfa`` its own test's,
        ``test`` ending in ``+tbd``); empty where the evidence does not reach the level
        or a candidate breaks a rule above.
    """
    best = getattr(search, "best", None)
    if best is None or TBD_STEPS < 1:
        return []
    level = TBD_PFA * _pfa(search) / TBD_STEPS
    min_half = getattr(search, "min_half_s", MIN_HALF_S)
    tt = list(times)
    out, log_p = [], 0.0
    for k in range(1, TBD_STEPS + 1):
        pr = _predict(tt, resolve_s, min_half)
        if pr is None:
            return []  # the stop rule: the predicted flight is not resolved
        tp, half = pr[0], pr[1]
        hit = best(tp - half, tp + half, tt[-1])
        if hit is None:
            return []  # no room for the test (the recording's end)
        tau = float(hit["tau_s"])
        j = _next_member(t, no_used, tau, resolve_s / 2)
        if (
            not hit["pfa_window"] < 1.0  # no evidence at all where the bounce is
            or abs(tau - tp) > half + LAG_S
            or not resolve_s <= tau - tt[-1] < tt[-1] - tt[-2]
            or any(abs(f["tau_s"] - tau) < resolve_s for f in found[-50:])
            or (j is not None and used[j])
        ):
            return []
        if j is None:
            hit["test"] = hit.get("test", "") + "+tbd"
            out.append((tau, -1, hit))
        else:
            out.append((float(t[j]), int(j), None))
        tt.append(out[-1][0])
        log_p += math.log(max(float(hit["pfa_window"]), 1e-300))
        if special.chdtrc(2 * k, -2.0 * log_p) <= level:
            return out
    return []


def _first_arrival(t, a, clipped, used, j: int, lo_s: float) -> int:
    """The earliest unused clipped detection at least ``FIRST_ARRIVAL_FRAC`` x ``a[j]``
    from ``max(lo_s, t[j] - FIRST_ARRIVAL_S)`` to detection ``j``, else ``j``."""
    for k in range(int(np.searchsorted(t, max(lo_s, t[j] - FIRST_ARRIVAL_S))), j):
        if clipped[k] and not used[k] and a[k] >= FIRST_ARRIVAL_FRAC * a[j]:
            return k
    return j


def _gap_eps(times: list, t_next: float, eps_hat: float, skip: int) -> float:
    """Flight ratio the bounce after ``times[-1]`` had if ``skip`` unheard bounces of
    ratio ``eps_hat`` lie before ``t_next``: at or above 1 the gap is not a drop's."""
    f0 = (t_next - times[-1]) / sum(eps_hat**q for q in range(skip + 1))
    return f0 / (times[-1] - times[-2])


def _pfa(search) -> float:
    """The false-alarm probability ``search`` accepts (1 for a plain callable)."""
    return float(getattr(search, "pfa", 1.0))


def _new_hit(search, tp, half, prev_s, resolve_s, found) -> dict | None:
    """``search`` in ``tp +- half`` after ``prev_s``; None for a hit that is not new."""
    hit = search(tp - half, tp + half, prev_s)
    if hit is None or hit["tau_s"] - prev_s < resolve_s:
        return None  # nothing, or the tail of the previous impact, not a new one
    if any(abs(f["tau_s"] - hit["tau_s"]) < resolve_s for f in found[-50:]):
        return None  # found already (by the walk of an overlapping chain)
    return hit


def _unheard(t_last: float, flight: float, eps_hat: float, t_next: float) -> list:
    """Times of the bounces not heard between ``t_last`` and ``t_next``.

    As many as the prediction (flights ``flight``, ``flight eps_hat``, ...) puts there,
    their flights scaled by one factor so that they and the one to ``t_next`` keep the
    ratio ``eps_hat`` and fill the gap: the walk predicts from consecutive bounces and
    goes on from these.
    """
    k, t_v, f = 0, t_last + flight, flight
    while t_v < t_next - 0.5 * f * eps_hat and k < 50:
        k += 1
        f *= eps_hat
        t_v += f
    if k == 0:
        return []
    f0 = (t_next - t_last) / sum(eps_hat**q for q in range(k + 1))
    out, t_v = [], t_last
    for q in range(k):
        t_v += f0 * eps_hat**q
        out.append(t_v)
    return out


def _walk_back(t, used, members: list, chain_t: list, a=None) -> None:
    """Prepend the first-pass detections where the chain predicts its earlier impacts.

    The prediction is that of :func:`_predict` on the time-reversed chain (flights grow
    by 1/eps going back); only detections are taken (the earlier impacts are the louder:
    with amplitudes ``a``, only one at least ``FIRST_ARRIVAL_FRAC`` as loud as the
    chain's first member).
    """
    back = [-v for v in reversed(chain_t)]
    while True:
        pr = _predict(back[-12:], 0.0)
        if pr is None:
            return
        tp, half = -pr[0], pr[1]
        first = members[0][1][1]
        quiet = used if a is None else used | (a < FIRST_ARRIVAL_FRAC * a[first])
        j = _next_member(t, quiet, tp, half)
        if j is None:
            return
        used[j] = True
        members.insert(0, (t[j], ("d", int(j))))
        back.append(-t[j])


def _first_later(rest, used, t, after_s) -> list:
    """``[j for j in rest if not used[j] and t[j] > after_s][:1]``: the walk uses only the
    first of these."""
    j = _first_later_kernel(rest, used, t, after_s)
    return [] if j < 0 else [int(j)]


@numba.njit(cache=True)
def _first_later_kernel(rest, used, t, after_s):
    for j in rest:
        if not used[j] and t[j] > after_s:
            return j
    return -1


def _next_member(t, used, tp, half):
    """The unused detection in ``tp +- half`` nearest to ``tp`` (the first of equals), or
    None (``t`` sorted)."""
    j = _nearest_unused(t, used, float(tp - half), float(tp + half), float(tp))
    return None if j < 0 else int(j)


@numba.njit(cache=True)
def _nearest_unused(t, used, lo_s, hi_s, tp):
    lo = np.searchsorted(t, lo_s)  # side "left", as the bounds were searched before
    hi = np.searchsorted(t, hi_s)
    best = -1
    bd = 0.0
    for j in range(lo, hi):
        if not used[j]:
            d = abs(t[j] - tp)
            if best < 0 or d < bd:
                best = j
                bd = d
    return best


@numba.njit(cache=True)
def _error_power(e, trim, trim_mean):
    """``(s2, c)``: the mean of the lowest ``trim`` share of ``e^2`` over ``trim_mean`` and
    ``[0, cumsum(e^2 / s2)]`` (empty where ``s2`` is 0), as numpy computes them
    (``np.sort(e2)[:k].mean()``: numpy's pairwise sum; ``np.cumsum``: in order)."""
    n = e.shape[0]
    e2 = e * e
    k = int(trim * n)
    s2 = (0.0 + _pairwise_sum(np.sort(e2), 0, k)) / k / trim_mean if k > 0 else 0.0
    if not s2 > 0:
        return s2, np.zeros(0)
    c = np.empty(n + 1)
    c[0] = 0.0
    if n:
        c[1] = e2[0] / s2
    for i in range(1, n):
        c[i + 1] = c[i] + e2[i] / s2
    return s2, c


@numba.njit(cache=True)
def _pairwise_sum(a, lo, n):
    """``a[lo:lo + n]`` summed in numpy's order (``pairwise_sum`` of its add reduction:
    blocks of <= 128 with 8 accumulators, larger ranges split in two halves whose sums
    are added; a mean adds the sum to 0). The halves are walked with a stack (numba
    does not cache recursive functions)."""
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_stage = np.empty(64, dtype=np.int64)
    vals = np.empty(64)
    top = 0
    nv = 0
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    while top >= 0:
        b, m, stage = s_lo[top], s_n[top], s_stage[top]
        if m <= 128:
            vals[nv] = _block_sum(a, b, m)
            nv += 1
            top -= 1
            continue
        m2 = m // 2
        m2 -= m2 % 8
        if stage == 0:  # the first half
            s_stage[top] = 1
            top += 1
            s_lo[top], s_n[top], s_stage[top] = b, m2, 0
        elif stage == 1:  # then the second
            s_stage[top] = 2
            top += 1
            s_lo[top], s_n[top], s_stage[top] = b + m2, m - m2, 0
        else:  # both summed: their sum
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return vals[0]


@numba.njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's ``pairwise_sum`` of at most 128 values: in order below 8, else 8
    accumulators, combined as ((0+1)+(2+3))+((4+5)+(6+7)), then the rest in order."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


class _Later:
    """A test's candidate in :meth:`WindowSearch.best`: its false-alarm probability
    ``pfa`` and ``finish()`` -> its hit (picked and timed), called only if it is chosen."""

    __slots__ = ("pfa", "finish")

    def __init__(self, pfa: float, finish: Callable):
        self.pfa, self.finish = pfa, finish


class WindowSearch:
    """The guided test in one window of a recording (module docstring).

    Parameters
    ----------
    det : acoustics.onset.BlockDetector
        The first pass's detector (its settings, high-pass and sub-sample picker).
    read : callable
        ``read(lo, hi)`` -> raw samples ``[lo, hi)`` of the analysed channel (absolute
        sample indices, clipped to the recording by the caller's reader).
    n_samples : int
        Length of the recording.
    floor_at : callable
        ``floor_at(tau_s)`` -> noise power per sample near ``tau_s`` (the first pass's).
    pfa : float
        False-alarm probability accepted per window.
    low_band_Hz : float or None
        High-pass of the second band tested (None: none).
    onset_error : bool
        Measure each hit's onset-stage error (``tau_err_onset_s``, ``tau_alt_onset_s``;
        module docstring); NaN if false.
    matched_filter : bool
        Where neither band's test fires, correlate the window with the chain's template
        (:mod:`acoustics.matched`; the walk calls :meth:`begin_chain`).
    """

    def __init__(
        self,
        det,
        read: Callable,
        n_samples: int,
        floor_at: Callable,
        pfa: float,
        *,
        low_band_Hz: float | None = LOW_BAND_HZ,
        onset_error: bool = True,
        matched_filter: bool = True,
        repick_error: bool = False,
    ):
        self.det = det
        self.read = read
        self.n = int(n_samples)
        self.floor_at = floor_at
        self.pfa = float(pfa)
        self.onset_error = bool(onset_error)
        self.repick_error = bool(repick_error)
        fs = det.fs_Hz
        self.m = tuple(sorted({max(4, int(round(w * fs))) for w in SCALES_S}))
        self.m_low = tuple(sorted({max(4, int(round(w * fs))) for w in LOW_SCALES_S}))
        self.m_pick = max(4, int(round(PICK_SCALE_S * fs)))
        self.back_low = max(self.m_pick, int(round(BACK_LOW_S * fs)))
        self.lag = int(round(LAG_S * fs))
        self.fit_len = max(4 * det.st.lpc_order, int(round(1e-2 * fs)))
        self.lpc_len = max(4 * det.st.lpc_order, int(round(det.st.lpc_window_s * fs)))
        self.sos_low = None
        f_lo = det.st.highpass_Hz
        if low_band_Hz is not None and low_band_Hz < 0.5 * det.st.highpass_Hz:
            self.sos_low = onset._highpass_sos(low_band_Hz, fs)
            f_lo = low_band_Hz
        self.warm = int(round(max(0.02, 20.0 / det.st.highpass_Hz) * fs))
        self.warm_low = int(round(max(0.02, 20.0 / f_lo) * fs)) - self.warm
        self.post = int(round(max(det.st.fwd_s, det.st.amplitude_window_s) * fs)) + 8
        self.back = int(round(2e-3 * fs))
        self.gap = int(round(1e-3 * fs))
        self.thr0 = float(special.chdtri(self.m_pick, ONSET_PFA))
        self.n_windows = 0
        self.low = None  # impacts that ring below 1 kHz: the test at a rate scaled to them
        if det.st.highpass_Hz < lowfreq.LOW_PATH_HZ:
            self.low = lowfreq.LowBandTest(
                highpass_Hz=det.st.highpass_Hz, fs_Hz=fs, lpc_order=det.st.lpc_order
            )
            self.post = max(self.post, self.low.max_scale + 8)
            self.min_half_s = max(MIN_HALF_S, self.low.min_half_s)
        self.matched = bool(matched_filter)
        self.mf_len = tuple(sorted({max(8, int(round(w * fs))) for w in MF_LENGTHS_S}))
        self.rp_back = int(round(REPICK_BACK_S * fs))
        self.n_matched = 0  # windows where only the matched filter found the impact
        self._chain_t = None
        self._tmpl = {}
        self._ar = None
        self._n_ext = 0  # samples read past the AR test's for the matched filter
        self._accept = self.pfa  # the tests' acceptance level (1 in :meth:`best`)
        self._defer = False  # in :meth:`best`: a candidate's hit timed only once chosen
        self.n_tentative = 0  # windows searched by :meth:`best`

    def begin_chain(self, tau_s: np.ndarray) -> None:
        """The walk starts a chain whose first-pass detections are ``tau_s`` (s): the
        matched filter's template is learned from them when first needed."""
        self._chain_t = np.asarray(tau_s, dtype=float)[:TEMPLATE_FROM]
        self._tmpl = {}  # per band, learned when first needed

    def _template(self, low: bool) -> np.ndarray | None:
        """The chain's template in the low band (``low``) or the detector's (None: no
        clean impact), learned once per chain (:func:`acoustics.matched.build_template`)."""
        if low in self._tmpl:
            return self._tmpl[low]
        fs = self.det.fs_Hz
        lead = int(round(TEMPLATE_LEAD_S * fs))
        warm = int(round(TEMPLATE_WARM_S * fs))
        n_len = self.mf_len[-1]
        if "raw" not in self._tmpl:  # the raw samples, read once for both bands
            segs, fracs = [], []
            for tau in self._chain_t:
                n0 = int(math.floor(tau * fs))
                lo, hi = n0 - lead - warm, n0 + n_len + matched.SINC_HALF + 2
                if lo >= 0 and hi <= self.n:
                    segs.append(np.asarray(self.read(lo, hi), dtype=np.float64))
                    fracs.append(tau * fs - n0)
            self._tmpl["raw"] = (np.array(segs), fracs)
        raw, fracs = self._tmpl["raw"]
        tmpl = None
        if fracs:
            sos = self.sos_low if low else self.det.sos
            tmpl = matched.build_template(
                list(signal.sosfilt(sos, raw, axis=-1)[:, warm:]),
                fracs,
                lead,
                n_len,
                min_isolation=10 ** (TEMPLATE_ISOLATION_DB / 10),
                n_max=TEMPLATE_N,
            )
        self._tmpl[low] = tmpl
        return tmpl

    def __call__(self, lo_s: float, hi_s: float, prev_s: float) -> dict | None:
        """The first of the window's tests to accept at ``pfa`` (module docstring), or None.

        Parameters
        ----------
        lo_s, hi_s : float
            The window, s.
        prev_s : float
            The previous impact, s (the background is fitted from 1 ms after it).

        Returns
        -------
        dict or None
            The impact (``tau_s``, the detector's columns, ``pfa`` of the test that found
            it, ``faint`` True, ``test`` its name), None where no test accepts.
        """
        self.n_windows += 1
        return next((h for _, h in self._tests(lo_s, hi_s, prev_s) if h is not None), None)

    def best(self, lo_s: float, hi_s: float, prev_s: float) -> dict | None:
        """The window's best candidate however weak, with its false-alarm probability.

        Every test of :meth:`__call__` is made without its acceptance threshold; of their
        candidates the one of least false-alarm probability is returned, timed as a hit
        of :meth:`__call__` (its ``pfa``: that test's). ``pfa_window`` is the window's
        own: the tests' Bonferroni combination ``min(1, W min_i p_i / w_i)`` with weights
        ``w_i`` their acceptance levels in units of ``pfa`` (1 for each AR test,
        ``MF_PFA`` for the matched filter) and ``W`` their sum over the tests tried; under
        the background alone ``P(pfa_window <= u) <= u``. Windows searched so are counted
        in ``n_tentative``, not ``n_windows``.

        Parameters
        ----------
        lo_s, hi_s, prev_s : float
            As for :meth:`__call__`, s.

        Returns
        -------
        dict or None
            The candidate with ``pfa_window``; None where no test could be made (too
            little room before the window or after it).
        """
        self.n_tentative += 1
        self._accept, self._defer = 1.0, True
        weights, cands = 0.0, []
        try:
            for name, hit in self._tests(lo_s, hi_s, prev_s):
                w = MF_PFA if name == "matched" else 1.0
                weights += w
                if hit is not None:
                    pfa = hit.pfa if isinstance(hit, _Later) else hit["pfa"]
                    cands.append((pfa / w, hit))
            if not cands:
                return None
            p, hit = min(cands, key=lambda c: c[0])
            if isinstance(hit, _Later):  # timed as it would have been in turn
                hit = hit.finish()
        finally:
            self._accept, self._defer = self.pfa, False
        hit["pfa_window"] = min(1.0, weights * p)
        return hit

    def _tests(self, lo_s: float, hi_s: float, prev_s: float):
        """The window's tests in turn, ``(name, hit or None)`` as each is made, at the
        acceptance level ``_accept`` (nothing when the window has no room): "ar" (the
        detector's band), "ar_low" (the low band), "matched"; or "low" alone
        (:mod:`acoustics.lowfreq`, the detector's band below 1 kHz)."""
        det = self.det
        fs = det.fs_Hz
        self.dbg = None
        a = int(np.floor(lo_s * fs))
        b = int(np.ceil(hi_s * fs))
        prev = int(round(prev_s * fs))
        fit_lo = max(prev + int(round(1e-3 * fs)), a - self.fit_len, 0)
        m_max = max(self.m[-1], self.m_low[-1])
        if b + self.lag + m_max + self.post > self.n or a - fit_lo < 16:
            return
        g0 = max(0, min(fit_lo, prev) - self.lpc_len - self.warm)
        g1 = min(self.n, b + self.lag + m_max + self.post)
        # the matched filter's longest template reads past the AR test's samples (which
        # alone set the test's background power: its result does not depend on this)
        n_mf = b + self.mf_len[-1] + 1
        self._n_ext = min(self.n, n_mf) - g1 if self.matched and self.low is None else 0
        self._n_ext = max(self._n_ext, 0)
        x = np.ascontiguousarray(self.read(g0, g1 + self._n_ext), dtype=np.float64)
        y = sos_filter(x, det.sos)  # scipy's sosfilt, the same values
        if self.low is not None:  # the detector's band is below 1 kHz: test it resolved
            yield "low", self._low_test(y, x, a - g0, b - g0, prev - g0, g0)
            return
        yield "ar", self._test(y, x, fit_lo - g0, a - g0, b - g0, prev - g0, g0)
        if self.sos_low is not None:
            # then the low band (impacts that ring below the high-pass): a second test at
            # pfa, its filter warmed up on the longer stretch before that its lower cut-off
            # needs
            g0l = max(0, g0 - self.warm_low)
            x_lo = np.concatenate([np.asarray(self.read(g0l, g0), dtype=np.float64), x])
            y_lo = sos_filter(x_lo, self.sos_low)[g0 - g0l :]
            yield (
                "ar_low",
                self._test(y_lo, x, fit_lo - g0, a - g0, b - g0, prev - g0, g0, self.m_low),
            )
        if self.matched:
            yield "matched", self._matched()

    def _scan(self, low, e, coef, nbg, k0, k1) -> tuple | None:
        """``(pfa, start, length)`` of the chain's template (band ``low``) whitened by the
        prediction-error filter ``coef`` in ``e``, starts ``k0..k1`` (None: no template
        or no room; a pfa above ``MF_PFA * pfa`` is a lower bound)."""
        tmpl = self._template(low)
        if tmpl is None:
            return None
        lengths = tuple(L for L in self.mf_len if k1 + L <= e.size)
        if not lengths or k1 < k0:
            return None
        w = np.convolve(tmpl, np.concatenate(([1.0], -coef[1:])))[: lengths[-1]]
        pfa, k, L, _ = matched.scan(
            e, w, k0, k1, lengths, n_background=nbg, pfa_max=max(MF_PFA, 1.0) * self._accept
        )
        return pfa, k, L

    def _matched(self) -> dict | None:
        """The matched-filter test in the widest band's window (module docstring of
        :mod:`acoustics.matched`), at ``MF_PFA`` x ``pfa``; its hit is timed like the
        others, by the detector's sub-sample picker from the template's best start."""
        if self._ar is None or self._chain_t is None:
            return None
        y, x, e, c, s2, coef, f0, a0, b0, prev0, g0, nbg = self._ar
        # template starts from the end of the AR fit (the background tested between it
        # and the window: a late prediction puts the onset there) to the window's end
        low = self.sos_low is not None
        res = self._scan(low, e, coef, nbg, nbg, b0 - f0)
        if res is None:
            return None
        pfa, k, L = res
        self.dbg_mf = pfa
        if pfa > MF_PFA * self._accept:
            return None
        # the window holds the impact unless the samples the AR tests read (to the last
        # sum's end past the window) contradict one starting at k: their correlation with
        # the template's first n_in samples is a |w_in|^2 + N(0, s2 |w_in|^2) for
        # e = a w + noise (a from the whole template); more than MF_INSIDE_Z sigma below
        # that, it is the edge of an impact beyond the window, which a long template
        # starting in the window overlaps (a ring below 1 kHz resembles its own shifts)
        w = np.convolve(self._template(low), np.concatenate(([1.0], -coef[1:])))[:L]
        reach = b0 - f0 + self.lag + (self.m_low if low else self.m)[-1]
        n_in = int(np.clip(reach - k, 0, L))
        a_hat = float(w @ e[k : k + L]) / float(w @ w)
        w2_in = float(w[:n_in] @ w[:n_in])
        r_in = float(w[:n_in] @ e[k : k + n_in])
        if r_in < a_hat * w2_in - MF_INSIDE_Z * math.sqrt(s2 * w2_in):
            return None
        self.n_matched += 1
        finish = functools.partial(self._matched_hit, self._ar, low, pfa, k, L)
        return _Later(pfa, finish) if self._defer else finish()

    def _matched_hit(self, ar, low, pfa, k, L) -> dict:
        """The matched filter's hit (:meth:`_matched`: the AR test's arrays ``ar``) at the
        template's best start ``k`` (length ``L``), picked and timed."""
        y, x, e, c, s2, coef, f0, a0, b0, prev0, g0, nbg = ar

        def pick(ee):  # the onset stage on the error ee: the template's best start
            r = self._scan(low, ee, coef, nbg, nbg, b0 - f0)
            return k if r is None else r[1]

        na = k + f0
        coarse = (
            self._onset_error(e, nbg, s2, 0, 0, 0, k, na + g0, pick=pick)
            if self.onset_error
            else np.nan
        )
        ratio = float(c[k + L] - c[k]) / L
        rp = (e, coef, s2, pick) if self.repick_error else None
        return self._hit(y, x, f0, na, prev0, g0, pfa, ratio, coarse, test="matched", repick=rp)

    def _low_test(self, y, x, a0, b0, prev0, g0) -> dict | None:
        """The test of a band below 1 kHz at its reduced rate (:mod:`acoustics.lowfreq`),
        the background fitted from 1 ms after the previous impact; indices into ``y``."""
        f0 = max(prev0 + self.gap, 0)
        gap = min(self.gap, (a0 - f0) // 3)
        out = self.low(y, f0, a0, b0, g0, gap, self.lag)
        if out is None:
            return None
        t, err, flag, pfa, s_max, m = out
        self.dbg = ("low", round(s_max, 1), m, pfa)
        if pfa > self._accept:
            return None
        na = int(np.clip(np.floor(t), f0, y.size - 1))
        timed = (np.array([t]), np.array([err]), None, np.array([flag]))
        return self._hit(y, x, f0, na, prev0, g0, pfa, s_max / m, 0.0, timed, test="low")

    def _test(self, y, x, f0, a0, b0, prev0, g0, scales=None) -> dict | None:
        """The test on the band-passed ``y`` (raw ``x``); indices into both, ``g0``: offset.

        ``scales``: the summing lengths in samples (None: the detector band's, ``self.m``;
        any other: the low band's, whose pick also looks ``back_low`` back).
        """
        det = self.det
        self._ar = None
        gap = min(self.gap, (a0 - f0) // 3)  # fitted before it, the background is tested
        p = min(det.st.lpc_order, (a0 - gap - f0) // 4)
        if p < 2 or f0 < p:
            return None
        seg = y[f0 : a0 - gap]
        ac = np.array([np.dot(seg[q:], seg[: seg.size - q]) for q in range(p + 1)])  # (BLAS, as @)
        if not ac[0] > 0:
            return None
        coef, _ = onset._levinson(ac, p)
        # the prediction error (FIR: lfilter's own path for a = 1, without its overhead)
        yy = y[f0 - p :]
        e = np.convolve(np.concatenate(([1.0], -coef[1:])), yy)[p : yy.size]
        # the background's error power: mean of the lowest 90 % of e^2 (robust to the
        # onset inside the window), over the fit, the gap, the window and what follows
        # (not the matched filter's extra samples); c: the cumulative sum of e^2 / s2
        # from 0 (e[k] is the error at y[f0 + k]), on over the extra samples
        n_e = e.size - self._n_ext
        s2, c = _error_power(e[:n_e], TRIM, _TRIM_MEAN)
        if not s2 > 0:
            return None
        if self._n_ext:
            c = np.concatenate([c, c[-1] + np.cumsum(e[n_e:] ** 2 / s2)])
        self._ar = (y, x, e, c, s2, coef, f0, a0, b0, prev0, g0, a0 - gap - f0)
        k0, k1 = a0 - f0, b0 - f0 + self.lag
        best = (2.0, 0, 0.0, self.m_pick)
        scales = self.m if scales is None else scales
        for m in scales:  # a sharp onset (0.25 ms) or a soft one, spread over 0.5-1 ms
            stat = c[k0 + m : k1 + m + 1] - c[k0 : k1 + 1]
            kb = int(np.argmax(stat))
            n_tests = len(scales) * (k1 - k0 + 1.0)  # every position tested (Bonferroni)
            pfa = min(1.0, n_tests * float(special.chdtrc(m, stat[kb])))
            if pfa < best[0]:
                best = (pfa, kb, float(stat[kb]), m)
        pfa, kb, s_max, m = best
        self.dbg = (p, round(s_max, 1), m, pfa)
        if pfa > self._accept:
            return None
        finish = functools.partial(self._ar_hit, self._ar, scales, pfa, kb, s_max, m)
        return _Later(pfa, finish) if self._defer else finish()

    def _ar_hit(self, ar, scales, pfa, kb, s_max, m) -> dict:
        """The AR test's hit (:meth:`_test`: its arrays ``ar``, its detection at ``kb``,
        scale ``m``), picked and timed."""
        y, x, e, c, s2, coef, f0, a0, b0, prev0, g0, nbg = ar
        k0 = a0 - f0
        # sample-level pick: the first 0.25 ms from the window start (less 0.25 ms) to the
        # detection whose error power alone is significant (one test at ONSET_PFA) marks
        # the first departure (not the loudest part of the impact); the AIC change point of
        # the error around it is the pick
        back = None if scales is self.m else self.back_low
        test = "ar" if scales is self.m else "ar_low"
        pick = None
        k_ar = self._onset(e, c, k0, kb, m, back)
        if self.matched and self._chain_t is not None and pfa > REPICK_PFA * self.pfa:
            # a weak hit: the chain's template, where it is significant from
            # REPICK_BACK_S before this pick to 0.25 ms after it, starts the impact (the
            # prediction error of a soft onset emerges from the background later than
            # the wave arrives)
            low = scales is not self.m
            lo_r = max(nbg, k_ar - self.rp_back)

            def pick(ee, k_ar=k_ar):
                r = self._scan(low, ee, coef, nbg, lo_r, k_ar + self.m_pick)
                return k_ar if r is None or r[0] > self.pfa else r[1]

            k_new = pick(e)
            if k_new != k_ar:
                test += "+matched"
            else:
                pick = None
            k_ar = k_new
        na = k_ar + f0
        coarse = (
            self._onset_error(e, nbg, s2, k0, kb, m, na - f0, na + g0, back, pick=pick)
            if self.onset_error
            else np.nan
        )
        rp = None
        if self.repick_error:

            def sample_pick(ee, k0=k0, kb=kb, m=m, back=back, pick=pick):
                return self._onset_doubled(ee, s2, k0, kb, m, back, pick)

            rp = (e, coef, s2, sample_pick)
        return self._hit(y, x, f0, na, prev0, g0, pfa, s_max / m, coarse, test=test, repick=rp)

    def _hit(
        self, y, x, f0, na, prev0, g0, pfa, ratio, coarse, timed=None, test="ar", repick=None
    ) -> dict:
        """The impact at the sample-level pick ``na`` (index into ``y``), timed by the
        detector's sub-sample picker (or ``timed``: its ``(t, err, None, flag)``, the
        onset amplitude then the amplitude); ``ratio``: the test's statistic per sample
        summed, ``coarse``: the onset stage's own error (samples), ``test``: which test
        found it ("ar", "ar_low", "low", "matched"; "+matched": re-picked); ``repick``:
        ``(e, coef, s2, sample_pick)`` for the parametric re-picks (:meth:`_repicks`;
        None: not measured, NaN)."""
        det = self.det
        fs = det.fs_Hz
        # an independent picker: the AIC change point of the signal itself (not of its
        # prediction error) over the 1 ms before the pick to 0.5 ms after it
        w1 = 4 * self.m_pick
        ly, hy = max(na - w1, f0), min(na + 2 * self.m_pick, y.size)
        dy = float(onset._aic_kernel(y, ly, hy)) - na if hy - ly > 8 else 0.0
        floor = float(self.floor_at(na / fs + g0 / fs))
        clip = det.clip_level if det.clip_level is not None else det.clip_seen
        if timed is None:
            timed = det.pick(
                y, x, np.array([na]), np.array([prev0]), np.array([floor]), clip, PRE_RING_GUIDED
            )
        tt, err, amp0, flag = timed
        namp = int(round(det.st.amplitude_window_s * fs))
        amp, clipped = onset._peak_kernel(y, x, np.array([na], dtype=np.int64), namp, clip)
        amp0 = amp if amp0 is None else amp0
        flag = int(flag[0]) | int(clipped[0])
        move, var = np.nan, np.nan
        if repick is not None:
            move, var = self._repicks(y, x, prev0, floor, clip, float(tt[0]), na + g0, f0, *repick)
        return {
            "tau_s": (tt[0] + g0) / fs,
            "tau_err_s": err[0] / fs,
            "amplitude": float(amp[0]),
            "snr_dB": float(10 * np.log10(max(amp[0] ** 2, 1e-300) / max(floor, 1e-300))),
            "onset_amplitude": float(amp0[0]),
            "trigger_ratio": ratio,
            "clipped": bool(flag & 1),
            "tail_removed": bool(flag & 2),
            "pick_failed": bool(flag & 4),
            "xcorr_skipped": det.method == "xcorr",
            "pfa": pfa,
            "faint": True,
            "tau_err_onset_s": coarse / fs,
            "tau_alt_onset_s": dy / fs,
            "test": test,
            "tau_repick_move_s": move / fs,
            "tau_repick_var_s2": var / fs**2,
        }

    def _repicks(self, y, x, prev0, floor, clip, t0, key, f0, e, coef, s2, sample_pick):
        """Mean and variance of the pick's move (samples, samples^2) when the pick is
        made again from scratch on copies of the window at twice the background power.

        Each of ``N_REPICK`` copies is ``y`` plus a realisation of the background as the
        test measured it: white Gaussian innovations ``w`` of power ``s2`` (the test's
        background error power) through the AR model's synthesis filter ``1 / A(z)``
        (``coef``: the background's spectrum), so the copy's prediction error is exactly
        ``e + w``. The sample-level stage runs on it (``sample_pick(e + w)``: the first
        significant 0.25 ms and its change point, with the threshold at the doubled power,
        or the template's best start), then the detector's sub-sample picker on the copy
        (noise power ``2 floor``; the copies side by side in one call, each followed by
        zeros); the move is its pick less ``t0``. Seeded by ``key`` (the pick's sample in
        the recording).
        """
        rng = np.random.default_rng((REPICK_SEED, int(key)))
        n, det = y.size, self.det
        w = rng.standard_normal((N_REPICK, n)) * math.sqrt(s2)
        # the copies side by side, each followed by zeros (the picker's window past its end)
        span = n + int(round(det.st.fwd_s * det.fs_Hz)) + 8
        off = np.arange(N_REPICK, dtype=np.int64) * span
        yb = np.zeros((N_REPICK, span))
        yb[:, :n] = y + signal.lfilter([1.0], np.concatenate(([1.0], -coef[1:])), w, axis=-1)
        xb = np.zeros((N_REPICK, span))
        xb[:, :n] = x[:n]
        k = np.array([sample_pick(e + w[r, f0:]) for r in range(N_REPICK)], dtype=np.int64)
        k = np.clip(k + f0, 0, n - 1) + off
        fl = np.full(N_REPICK, 2.0 * floor)
        t = det.pick(yb.ravel(), xb.ravel(), k, prev0 + off, fl, clip, PRE_RING_GUIDED)[0]
        moves = t - off - t0
        return float(moves.mean()), float(moves.var(ddof=1))

    def _onset(self, e, c, k0, kb, m, back=None) -> int:
        """Sample-level pick (index into ``e``) from the cumulative ``c`` of ``e^2 / s^2``.

        ``back``: samples before the first significant 0.25 ms where the AIC change point
        is looked for (None: 0.25 ms).
        """
        m0 = self.m_pick
        lo = max(k0 - m0, 0)
        s0 = c[lo + m0 : k0 + kb + m + 1] - c[lo : k0 + kb + m - m0 + 1]
        over = np.flatnonzero(s0 > self.thr0)
        first = lo + (int(over[0]) if over.size else kb)
        # the AIC change point of the error from 0.25 ms (or ``back``) before it to 0.5 ms
        # after it
        lo = max(first - m0, 0) if back is None else max(first - back, 0)
        hi = min(first + 2 * m0, e.size)
        return int(onset._aic_kernel(e, lo, hi)) if hi - lo > 8 else first

    def _onset_doubled(self, ee, s2, k0, kb, m, back, pick) -> int:
        """The sample-level pick on a prediction error ``ee`` at twice the background power
        ``s2`` (a copy with background added): ``pick(ee)``, or :meth:`_onset` with its
        threshold at the doubled power (None ``pick``)."""
        if pick is not None:
            return pick(ee)
        cb = np.concatenate([[0.0], np.cumsum(ee * ee / (2.0 * s2))])
        return self._onset(ee, cb, k0, kb, m, back)

    def _onset_error(self, e, nbg, s2, k0, kb, m, k_pick, key, back=None, *, pick=None) -> float:
        """Error of the sample-level pick (samples) measured on this onset (SIMEX).

        The onset stage (:meth:`_onset`) is re-run ``N_ONSET_REPLICATES`` times on the
        prediction error with a block-bootstrap resample of the background's own error
        (``e[:nbg]``, the fit stretch before the window) added, i.e. at twice
        the background power, with the threshold at that power. The mean move of the
        pick, less its standard error, is the noise-induced bias of this pick at the
        recorded level (SIMEX, linear extrapolant, as in :mod:`acoustics.uncertainty`):
        a faint onset emerges from the background later than it starts. Half the
        replicates' variance (their noise power is doubled) is the pick's scatter. Both
        are added in quadrature. Seeded by ``key`` (the pick's sample in the recording).
        ``pick``: ``pick(e)`` -> the onset stage's pick on the error ``e`` (None: that of
        the AR test, :meth:`_onset`).
        """
        blk = self.m_pick
        if nbg < 2 * blk:
            return 0.0
        bg = e[:nbg]
        rng = np.random.default_rng((ONSET_SEED, int(key)))
        nblk = -(-e.size // blk)
        moves = np.empty(N_ONSET_REPLICATES)
        for r in range(N_ONSET_REPLICATES):
            starts = rng.integers(0, nbg - blk + 1, nblk)
            extra = bg[(starts[:, None] + np.arange(blk)[None, :]).ravel()[: e.size]]
            moves[r] = self._onset_doubled(e + extra, s2, k0, kb, m, back, pick) - k_pick
        mu = float(moves.mean())
        var = float(moves.var(ddof=1))
        bias2 = max(mu * mu - var / N_ONSET_REPLICATES, 0.0)
        return math.sqrt(bias2 + 0.5 * var)
