"""Drop sequences, impact speeds and the COR of every bounce (seed paper Eq. (2)).

With impact times ``tau_1 < tau_2 < ...`` of one drop, the flight before impact ``i``
lasts ``dtau_i = tau_i - tau_{i-1}``. Without air drag the flight is symmetric, so the
ball leaves impact ``i-1`` and arrives at impact ``i`` with the same speed
``V_i = (g/2) dtau_i`` (Eq. (2)), and the COR of impact ``i`` is

    eps_i = V'_i / V_i = dtau_{i+1} / dtau_i.

Uncertainty (derived here). With ``d1 = t2 - t1`` and ``d2 = t3 - t2`` (``t2`` the impact
whose COR is measured), ``eps = d2/d1`` and

    d eps/d t1 = d2/d1^2,   d eps/d t3 = 1/d1,   d eps/d t2 = -(d1 + d2)/d1^2,

so for independent timing errors ``s1, s2, s3`` (``tau_err_s``)

    eps_err^2 = (d2 s1 / d1^2)^2 + ((d1 + d2) s2 / d1^2)^2 + (s3 / d1)^2.

``t2`` enters both intervals with opposite signs: the error of eps is dominated by it
and is *not* ``eps sqrt((s_d1/d1)^2 + (s_d2/d2)^2)`` with independent interval errors.
Neighbouring eps share two of their three times, so their errors are correlated
(covariance not reported). ``V_err_mps = (g/2) sqrt(s_{i-1}^2 + s_i^2)``.

Drag hook: with ``speed_from_dtau`` (dtau -> impact speed at the end of a flight) and
optionally ``launch_speed_from_dtau`` (dtau -> launch speed at its start; default the
same function), ``V_i = speed_from_dtau(dtau_i)`` and
``eps_i = launch_speed_from_dtau(dtau_{i+1}) / V_i``; the error is propagated through
them by central differences. ``model/drag.py`` provides both maps.

Sequences. By default (``split="track"``, :func:`track_sequences`) the impacts of one drop
are found as the best chain of detections with shrinking flights (echoes, rattles,
pick-up noise and periodic clicks inside a drop are not impacts; they are listed in
``attrs["rejected_tau_s"]``). With ``split="gap"`` every detection is an impact and a new
drop starts where an interval exceeds ``split_factor`` times the previous one (a
doubled interval from a missed impact is at most ``1 + eps`` < 2 times the previous one)
or exceeds ``max_flight_s``.

Flags (column ``flag``; several are joined by ``;``; empty = consistent):

``missed?``
    the flight before this impact is >= ``missed_factor`` (1.5) times what both
    neighbouring flights predict with the sequence's median eps: an impact between
    this one and the previous was probably not detected.
``double?``
    the flight before this impact is <= ``double_factor`` (0.6) times what the previous
    flight predicts: probably an extra (double) hit or a spurious detection.
``unresolved``
    the flight before this impact is shorter than ``resolve_s`` (what the detector
    resolves): the sequence ends here; later impacts of the sequence are also marked.
``end``
    last impact of a sequence (its eps is undefined).
``isolated``
    a sequence of one impact: a single click (handling or pick-up noise, a lone impact).
``short``
    a sequence of two impacts (one flight, no eps).
``eps>1``
    the measured eps exceeds 1 (legitimate for spinning or non-spherical particles;
    kept, never clipped).

References
----------
Seed paper Sec. 1, Eq. (2); Sec. 2.1 (measurement errors of the COR).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
import pandas as pd

from model.constants import G_MPS2
from model.errors import ParameterError

__all__ = ["impact_table", "eps_and_error", "FLAGS"]

PRIOR_EPS = 0.9  # first-pass prior of the chain search (any bouncing ball: 0.5 < eps < 1)
PRIOR_LOG_TOL = 1.0  # ... with a wide tolerance in ln(ratio) below 0.9 (eps down to 0.3)
PRIOR_LOG_TOL_UP = 0.1  # ... and a narrow one above (equal flights: a machine, not a ball)
ECHO_S = 0.03  # detections within 30 ms after an impact may be its echoes (skipped freely)
FIRST_ARRIVAL_S = 0.015  # an earlier detection up to 15 ms (and 0.3 flights) before a member
FIRST_ARRIVAL_FRAC = 0.5  # ... at least half as loud is the impact, the member its echo
MIN_LOG_TOL = 0.1  # second pass: tolerance in ln(ratio) at least 10 % (eps drifts with V)
FLAGS = ("missed?", "double?", "unresolved", "end", "isolated", "short", "eps>1")


def eps_and_error(
    tau_s: np.ndarray,
    tau_err_s: np.ndarray,
    *,
    speed_from_dtau=None,
    launch_speed_from_dtau=None,
    g_mps2: float = G_MPS2,
):
    """Impact speed, COR and their errors of one sequence (Eq. (2)).

    Parameters
    ----------
    tau_s, tau_err_s : ndarray, shape (n,)
        Sorted impact times of one sequence and their 1-sigma errors, in s.
    speed_from_dtau, launch_speed_from_dtau : callable, optional
        Drag-corrected maps (see the module docstring); default ``(g/2) dtau``.
    g_mps2 : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    dtau_s, V_mps, V_err_mps, eps, eps_err : ndarray, shape (n,)
        NaN where undefined (``dtau``, ``V`` for the first impact, ``eps`` for the first
        and the last).
    """
    t = np.asarray(tau_s, dtype=float)
    s = np.asarray(tau_err_s, dtype=float)
    n = t.size
    dtau = np.full(n, np.nan)
    V = np.full(n, np.nan)
    V_err = np.full(n, np.nan)
    eps = np.full(n, np.nan)
    eps_err = np.full(n, np.nan)
    if n < 2:
        return dtau, V, V_err, eps, eps_err
    d = np.diff(t)
    dtau[1:] = d
    if speed_from_dtau is None:
        V[1:] = 0.5 * g_mps2 * d
        V_err[1:] = 0.5 * g_mps2 * np.hypot(s[1:], s[:-1])
        if n >= 3:
            d1, d2 = d[:-1], d[1:]
            s1, s2, s3 = s[:-2], s[1:-1], s[2:]
            eps[1:-1] = d2 / d1
            eps_err[1:-1] = np.sqrt(
                (d2 * s1 / d1**2) ** 2 + ((d1 + d2) * s2 / d1**2) ** 2 + (s3 / d1) ** 2
            )
        return dtau, V, V_err, eps, eps_err
    imp = speed_from_dtau
    lau = launch_speed_from_dtau or speed_from_dtau

    def deriv(f, x):
        h = 1e-6 * x
        return (np.asarray(f(x + h), float) - np.asarray(f(x - h), float)) / (2 * h)

    Vi = np.asarray(imp(d), dtype=float)
    dVi = deriv(imp, d)
    V[1:] = Vi
    V_err[1:] = np.abs(dVi) * np.hypot(s[1:], s[:-1])
    if n >= 3:
        d1, d2 = d[:-1], d[1:]
        S, dS = Vi[:-1], dVi[:-1]
        L = np.asarray(lau(d2), dtype=float)
        dL = deriv(lau, d2)
        s1, s2, s3 = s[:-2], s[1:-1], s[2:]
        e = L / S
        de_dd2 = dL / S
        de_dd1 = -L * dS / S**2
        # t1 enters d1 with -, t2 enters d1 with + and d2 with -, t3 enters d2 with +
        eps[1:-1] = e
        eps_err[1:-1] = np.sqrt(
            (de_dd1 * s1) ** 2 + ((de_dd1 - de_dd2) * s2) ** 2 + (de_dd2 * s3) ** 2
        )
    return dtau, V, V_err, eps, eps_err


@numba.njit(cache=True)
def _chain_kernel(t, w, alive, lo, hi, max_flight, max_pred, rho, sig, sig_up, la, echo_s):
    """Best chain of alive detections whose successive flight ratios lie in [lo, hi].

    Dynamic programming over pairs (k, j), k < j: ``score[j, q]`` is the score of the best
    chain ending with ``(k, j)`` where ``k`` is the q-th alive predecessor of ``j`` within
    ``max_flight`` (at most ``max_pred`` of them). A chain of two scores 2; each further
    impact adds ``1 - (ln(ratio/rho)/sig)^2`` (sig_up above rho; 1 if ``rho <= 0``), so a
    spurious detection that splits one flight into two (ratios far from rho) lowers the
    score; + 1e-3 * weight per impact (weights in [0, 1]: louder chains win ties).
    A link k -> j that skips a detection as loud as the quieter of the two (within 3 dB,
    log10 amplitudes ``la``) costs 1 per such detection, unless it comes within
    ``echo_s`` after k and is weaker than k (an echo):
    taking every other impact of a drop, or a subset of a machine's periodic clicks, is
    not a bouncing ball.
    Returns the chain's indices.
    """
    n = t.shape[0]
    P = max_pred
    pred = -np.ones((n, P), dtype=np.int64)
    score = np.full((n, P), -1.0)
    back = -np.ones((n, P), dtype=np.int64)
    skip = np.zeros((n, P))
    for j in range(n):
        if not alive[j]:
            continue
        q = 0
        k = j - 1
        while k >= 0 and q < P and t[j] - t[k] <= max_flight:
            if alive[k]:
                pred[j, q] = k
                lim = min(la[k], la[j]) - 0.15  # 3 dB
                c = 0.0
                for i in range(k + 1, j):
                    echo = t[i] - t[k] <= echo_s and la[i] < la[k] - 0.05  # 1 dB weaker
                    if alive[i] and not echo and la[i] >= lim:
                        c += 1.0
                skip[j, q] = c
                score[j, q] = 2.0 - c + 1e-3 * (w[j] + w[k])
                q += 1
            k -= 1
    best = -1.0
    bj = -1
    bq = -1
    for j in range(n):
        if not alive[j]:
            continue
        for q in range(P):
            k = pred[j, q]
            if k < 0:
                break
            dj = t[j] - t[k]
            for r in range(P):
                m = pred[k, r]
                if m < 0:
                    break
                dk = t[k] - t[m]
                ratio = dj / dk
                if lo <= ratio <= hi:
                    reward = 1.0
                    if rho > 0.0:
                        # tolerance sig below rho, sig_up above it
                        z = np.log(ratio / rho) / (sig if ratio < rho else sig_up)
                        reward = 1.0 - z * z
                    c = score[k, r] + reward - skip[j, q] + 1e-3 * w[j]
                    if c > score[j, q]:
                        score[j, q] = c
                        back[j, q] = r
            if score[j, q] > best:
                best = score[j, q]
                bj = j
                bq = q
    out = np.empty(n, dtype=np.int64)
    m = 0
    if bj < 0:
        return out[:0]
    j = bj
    q = bq
    while True:
        out[m] = j
        m += 1
        k = pred[j, q]
        r = back[j, q]
        if r < 0:
            out[m] = k
            m += 1
            break
        j = k
        q = r
    return out[:m][::-1].copy()


def _first_arrivals(
    ch: np.ndarray,
    t: np.ndarray,
    a: np.ndarray,
    alive: np.ndarray,
    *,
    window_s: float = FIRST_ARRIVAL_S,
    frac: float = FIRST_ARRIVAL_FRAC,
) -> np.ndarray:
    """Replace each chain member by the earliest comparable detection just before it.

    The sound of an impact is its *first* loud arrival; a room echo or a reflection is
    a later copy. When a detection at least ``frac`` as loud as the chain member lies
    up to ``min(window_s, 0.3 x flight before it)`` earlier and is not itself in the
    chain, it is the impact and the chain member its echo.
    """
    return _first_arrivals_kernel(
        np.asarray(ch, dtype=np.int64),
        np.asarray(t, dtype=np.float64),
        np.asarray(a, dtype=np.float64),
        np.asarray(alive, dtype=np.bool_),
        float(window_s),
        float(frac),
    )


@numba.njit(cache=True)
def _first_arrivals_kernel(ch, t, a, alive, window_s, frac):
    """:func:`_first_arrivals` on checked arrays (a copy of ``ch``, the members replaced)."""
    ch = ch.copy()
    in_chain = np.zeros(t.size, dtype=np.bool_)
    for q in range(ch.size):
        in_chain[ch[q]] = True
    for q in range(ch.size):
        j = ch[q]
        w = window_s if q == 0 else min(window_s, 0.3 * (t[j] - t[ch[q - 1]]))
        k0 = np.searchsorted(t, t[j] - w)  # side "left"
        for k in range(k0, j):
            if alive[k] and not in_chain[k] and a[k] >= frac * a[j]:
                in_chain[j] = False
                in_chain[k] = True
                ch[q] = k
                break
    return ch


@numba.njit(cache=True)
def _median(v):
    """``numpy.median`` of a 1-D float array, the same value, without its per-call cost.

    The middle of the sorted values, or the mean of the two middle ones, summed and
    divided as ``numpy.mean`` does (``(0 + ((0 + a) + b)) / 2``: the same sign of a zero);
    NaN if a value is NaN (or none is given).
    """
    n = v.shape[0]
    if n == 0:
        return np.nan
    for i in range(n):
        if np.isnan(v[i]):
            return np.nan
    s = np.sort(v)
    if n % 2 == 1:
        return (0.0 + (0.0 + s[n // 2])) / 1.0
    return (0.0 + ((0.0 + s[n // 2 - 1]) + s[n // 2])) / 2.0


def _merge_missed(chains: list, t: np.ndarray, log_tol: float, min_length: int) -> list:
    """Join consecutive chains that one missed impact between them explains."""
    out: list = []
    for c in chains:
        if out and len(out[-1]) >= min_length and len(c) >= min_length:
            p = out[-1]
            dp = np.diff(t[p])
            rho = float(_median(dp[1:] / dp[:-1]))
            gap = t[c[0]] - t[p[-1]]
            d_next = t[c[1]] - t[c[0]]
            ok1 = abs(np.log(gap / dp[-1] / (rho * (1 + rho)))) < log_tol
            ok2 = abs(np.log(d_next / gap * (1 + rho) / rho**2)) < log_tol
            if ok1 and ok2:
                out[-1] = np.concatenate([p, c])
                continue
        out.append(c)
    return out


def _plausible(t: np.ndarray, max_eps_mad: float) -> bool:
    eps = np.diff(t)[1:] / np.diff(t)[:-1]
    med = float(_median(eps))
    if med > 1.2 or abs(med - 1.0) < 2e-3:  # flights that do not shrink: a periodic sound
        return False
    return eps.size < 2 or float(_median(np.abs(eps - med))) <= max_eps_mad * (
        1.0 if eps.size > 2 else 0.5
    )


def track_sequences(
    tau_s: np.ndarray,
    amplitude: np.ndarray | None = None,
    *,
    eps_range: tuple[float, float] = (0.3, 1.5),
    max_flight_s: float = 5.0,
    min_length: int = 4,
    max_eps_mad: float = 0.15,
    log_tol: float = 0.3,
    max_pred: int = 12,
) -> np.ndarray:
    """Assign detections to bouncing sequences; -1 for those inside a sequence but not in it.

    The impacts of one drop form a chain whose successive flight ratios (the eps of
    Eq. (2)) lie in ``eps_range``; room echoes, rattles and clicks during a drop do not
    (an echo ~10 ms after an impact makes a flight ratio of ~0.05 with the flight before
    it). Within each stretch of detections without a gap longer than ``max_flight_s``,
    the longest such chain (louder chains win ties) is a sequence; detections inside its
    time span that are not in it are rejected (label -1); the stretches before and after
    it are searched again. The chain is found in two passes, each the best-scoring chain
    where each flight ratio ``r`` scores ``1 - (ln(r/rho)/tol)^2``: first with a prior
    ``rho = 0.9``, ``tol = 1`` below and 0.1 above it (equal or growing flights score < 0:
    no chain bridges two drops through pick-up clicks or follows a machine's periodic
    clicks), then with ``rho`` the first chain's median ratio and ``tol`` five times the
    robust (MAD) scatter of its ln ratios, between 0.1 and ``log_tol`` (so an echo that
    splits a flight into a short and a long part, ratios ~0.3 and ~2, costs more than it
    adds). A link that skips a detection as loud as its ends (not an echo: within 30 ms
    and weaker) costs 1 more (:func:`_chain_kernel`). A chain needs
    ``min_length`` = 4 impacts (two eps). Two consecutive chains separated by what one
    missed impact explains (flight ratios ``rho (1 + rho)`` then ``rho^2 / (1 + rho)``,
    each within ``log_tol``) are one sequence (:func:`impact_table` flags ``missed?``).
    Detections that belong to no chain of ``min_length`` are kept as their own short
    sequences (a single impact, an isolated click), flagged by :func:`impact_table`; so
    are those of a chain that does not look like a bouncing ball (median eps > 1.2 or
    within 0.002 of 1: periodic clicks of a machine; or a median absolute deviation of
    eps above ``max_eps_mad``, half that for a chain of 4: random clicks). ``eps_range``
    admits eps > 1 (spin) up to 1.5.

    Returns
    -------
    labels : ndarray of int, shape (n,)
        Sequence number per detection (in time order, from 0) or -1; ``tau_s`` must be
        sorted.
    """
    t = np.asarray(tau_s, dtype=float)
    n = t.size
    a = np.ones(n) if amplitude is None else np.asarray(amplitude, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        la = np.log10(np.maximum(a, 1e-300))
    w = (la - la.min()) / (np.ptp(la) or 1.0) if n else la
    lab = np.full(n, -2, dtype=np.int64)  # -2: not yet decided
    stack = [(0, n)]
    chains = []
    while stack:
        i0, i1 = stack.pop()
        if i1 - i0 <= 0:
            continue
        # split at gaps longer than max_flight_s
        gaps = np.flatnonzero(np.diff(t[i0:i1]) > max_flight_s)
        if gaps.size:
            cuts = [i0, *(i0 + gaps + 1), i1]
            stack.extend(zip(cuts[:-1], cuts[1:], strict=True))
            continue
        if i1 - i0 < min_length:
            if i1 - i0 == n:  # the whole recording is 1-3 impacts: keep them together
                chains.append(np.arange(i0, i1))
            else:  # a few clicks between drops or around a chain: isolated
                chains.extend(np.array([j]) for j in range(i0, i1))
            continue
        # the DP runs on this stretch only (local indices, shifted back by i0)
        ts, ws, las = t[i0:i1], w[i0:i1], la[i0:i1]
        alive = np.ones(i1 - i0, dtype=np.bool_)
        # first pass: a generic prior (eps ~ 0.9, wide tolerance) so that no chain can
        # "bridge" two drops through pick-up clicks with growing flights
        ch = _chain_kernel(
            ts,
            ws,
            alive,
            eps_range[0],
            eps_range[1],
            max_flight_s,
            max_pred,
            PRIOR_EPS,
            PRIOR_LOG_TOL,
            PRIOR_LOG_TOL_UP,
            las,
            ECHO_S,
        )
        if ch.size >= min_length:  # second pass: reward flight ratios near the chain's median
            lr = np.log(np.diff(ts[ch])[1:] / np.diff(ts[ch])[:-1])
            rho = float(np.exp(_median(lr)))
            # tolerance from the chain's own scatter (robust: 5 x the MAD-sigma of ln r)
            mad = 5 * 1.4826 * _median(np.abs(lr - _median(lr)))
            tol = float(min(max(mad, MIN_LOG_TOL), log_tol))  # (np.clip's value, NaN kept)
            ch = _chain_kernel(
                ts,
                ws,
                alive,
                eps_range[0],
                eps_range[1],
                max_flight_s,
                max_pred,
                rho,
                tol,
                tol,
                las,
                ECHO_S,
            )
        ch = ch + i0
        alive = np.zeros(n, dtype=np.bool_)
        alive[i0:i1] = True
        if ch.size < min_length or not _plausible(t[ch], max_eps_mad):
            chains.extend(np.array([j]) for j in range(i0, i1))
            continue
        ch = _first_arrivals(ch, t, a, alive)
        lab[ch[0] : ch[-1] + 1] = -1
        chains.append(ch)
        stack.append((i0, int(ch[0])))
        stack.append((int(ch[-1]) + 1, i1))
    chains.sort(key=lambda c: t[c[0]])
    chains = _merge_missed(chains, t, log_tol, min_length)
    for k, c in enumerate(chains):
        lab[c] = k
    lab[lab == -2] = -1
    return lab


def _split(t: np.ndarray, split_factor: float, max_flight_s: float) -> np.ndarray:
    seq = np.zeros(t.size, dtype=np.int64)
    k = 0
    prev = np.inf
    for j in range(1, t.size):
        d = t[j] - t[j - 1]
        if d > max_flight_s or (np.isfinite(prev) and d > split_factor * prev):
            k += 1
            prev = np.inf
        else:
            prev = d
        seq[j] = k
    return seq


def _flags(dtau, eps, resolve_s, missed_factor, double_factor):
    n = dtau.size
    flags = [[] for _ in range(n)]
    if n < 3:
        for f in flags:
            f.append("isolated" if n == 1 else "short")
        if n == 2:
            flags[-1].append("end")
        return flags
    rho = np.nanmedian(eps)
    for j in range(2, n):
        pred_prev = dtau[j - 1] * rho
        ok_next = j + 1 < n
        pred_next = dtau[j + 1] / rho if ok_next else np.nan
        if dtau[j] >= missed_factor * pred_prev and (
            not ok_next or dtau[j] >= missed_factor * pred_next
        ):
            flags[j].append("missed?")
        if dtau[j] <= double_factor * pred_prev:
            flags[j].append("double?")
    unres = np.flatnonzero(dtau < resolve_s)
    if unres.size:
        for j in range(unres[0], n):
            flags[j].append("unresolved")
    for j in range(n):
        if eps[j] > 1:
            flags[j].append("eps>1")
    flags[-1].append("end")
    return flags


def impact_table(
    tau_s,
    tau_err_s=None,
    *,
    amplitude=None,
    g_mps2: float = G_MPS2,
    split: str = "track",
    eps_range: tuple[float, float] = (0.3, 1.5),
    split_factor: float = 3.0,
    max_flight_s: float = 5.0,
    resolve_s: float = 2.5e-3,
    missed_factor: float = 1.5,
    double_factor: float = 0.6,
    speed_from_dtau: Callable | None = None,
    launch_speed_from_dtau: Callable | None = None,
    labels=None,
) -> pd.DataFrame:
    """Split impacts into drop sequences and compute Eq. (2) with errors and flags.

    Parameters
    ----------
    tau_s : array_like, shape (n,)
        Impact times in s (any order; sorted here).
    tau_err_s : array_like, shape (n,), optional
        1-sigma timing errors in s (default 0).
    amplitude : array_like, shape (n,), optional
        Detection amplitudes (break ties between chains in ``split="track"``).
    g_mps2 : float
        Gravitational acceleration, m/s^2 (positive).
    split : {"track", "gap"}
        ``"track"`` (default): :func:`track_sequences` (bouncing chains; echoes and clicks
        inside a drop are rejected and listed in ``attrs["rejected_tau_s"]``).
        ``"gap"``: every detection is an impact; a flight longer than ``split_factor``
        times the previous one or than ``max_flight_s`` starts a new sequence.
    eps_range : (float, float)
        Flight ratios allowed inside a chain (``split="track"``).
    split_factor : float
        See ``split="gap"``.
    max_flight_s : float
        A gap longer than this always starts a new sequence (5 s: a drop from 30 m).
    resolve_s : float
        Shortest flight the detector resolves (its ``min_interval_s``).
    missed_factor, double_factor : float
        Thresholds of the ``missed?`` and ``double?`` flags (see the module docstring).
    speed_from_dtau, launch_speed_from_dtau : callable, optional
        Drag hook (module docstring); default the drag-free Eq. (2).
    labels : array_like of int, shape (n,), optional
        Sequence label per impact (in the order of ``tau_s``; -1 = not an impact), as
        :func:`track_sequences` returns them, e.g. from the guided walk of
        :func:`acoustics.guided.walk_chains`; given, ``split`` is not used.

    Returns
    -------
    DataFrame
        Columns ``sequence`` (from 0), ``i`` (impact number within the sequence, from 1),
        ``tau_s``, ``tau_err_s``, ``dtau_s`` (flight before impact i), ``V_mps`` (speed
        before impact i), ``V_err_mps``, ``eps`` (COR of impact i), ``eps_err``, ``flag``,
        and ``row`` (index of the impact in the sorted input); NaN where undefined.
        ``attrs["rejected_tau_s"]``: detections not taken as impacts.

    References
    ----------
    Seed paper Eq. (2).
    """
    cols, rejected = _impact_columns(
        tau_s,
        tau_err_s,
        amplitude=amplitude,
        g_mps2=g_mps2,
        split=split,
        eps_range=eps_range,
        split_factor=split_factor,
        max_flight_s=max_flight_s,
        resolve_s=resolve_s,
        missed_factor=missed_factor,
        double_factor=double_factor,
        speed_from_dtau=speed_from_dtau,
        launch_speed_from_dtau=launch_speed_from_dtau,
        labels=labels,
    )
    tab = pd.DataFrame(cols)
    tab.attrs["rejected_tau_s"] = rejected
    return tab


def _impact_columns(
    tau_s,
    tau_err_s,
    *,
    amplitude,
    g_mps2,
    split,
    eps_range,
    split_factor,
    max_flight_s,
    resolve_s,
    missed_factor,
    double_factor,
    speed_from_dtau,
    launch_speed_from_dtau,
    labels=None,
) -> tuple[dict, list]:
    """:func:`impact_table` as a dict of numpy columns and the rejected times (no pandas)."""
    t = np.asarray(tau_s, dtype=float).ravel()
    s = np.zeros_like(t) if tau_err_s is None else np.asarray(tau_err_s, dtype=float).ravel()
    if s.shape != t.shape:
        raise ParameterError(f"tau_err_s has {s.size} values for {t.size} impact times")
    if not (np.isfinite(t).all() and np.isfinite(s).all()):
        raise ParameterError("impact times and their errors must be finite")
    if (s < 0).any():
        raise ParameterError("timing errors tau_err_s must be >= 0")
    if not (np.isfinite(g_mps2) and g_mps2 > 0):
        raise ParameterError(f"g_mps2 must be > 0 (the magnitude of g), got {g_mps2!r}")
    if split_factor <= 1 or max_flight_s <= 0 or resolve_s < 0:
        raise ParameterError("split_factor must be > 1, max_flight_s > 0, resolve_s >= 0")
    if split not in ("track", "gap"):
        raise ParameterError(f"split must be 'track' or 'gap', got {split!r}")
    if not 0 < eps_range[0] < 1 < eps_range[1]:
        raise ParameterError(f"eps_range must satisfy 0 < lo < 1 < hi, got {eps_range!r}")
    order = np.argsort(t, kind="stable")
    t, s = t[order], s[order]
    amp = None if amplitude is None else np.asarray(amplitude, dtype=float).ravel()[order]
    if t.size > 1 and (np.diff(t) <= 0).any():
        raise ParameterError("impact times must be distinct")
    if labels is not None:
        seq = np.asarray(labels, dtype=np.int64).ravel()
        if seq.shape != t.shape:
            raise ParameterError(f"labels has {seq.size} values for {t.size} impact times")
        seq = seq[order]
    elif split == "track":
        seq = track_sequences(t, amp, eps_range=eps_range, max_flight_s=max_flight_s)
    else:
        seq = _split(t, split_factor, max_flight_s)
    rows = np.flatnonzero(seq >= 0)
    rejected = t[seq < 0]
    t, s, seq = t[rows], s[rows], seq[rows]
    cols = {k: np.full(t.size, np.nan) for k in ("dtau_s", "V_mps", "V_err_mps", "eps", "eps_err")}
    flag = np.empty(t.size, dtype=object)
    idx = np.zeros(t.size, dtype=np.int64)
    for k in np.unique(seq):
        m = np.flatnonzero(seq == k)
        res = eps_and_error(
            t[m],
            s[m],
            speed_from_dtau=speed_from_dtau,
            launch_speed_from_dtau=launch_speed_from_dtau,
            g_mps2=g_mps2,
        )
        for name, v in zip(("dtau_s", "V_mps", "V_err_mps", "eps", "eps_err"), res, strict=True):
            cols[name][m] = v
        idx[m] = np.arange(1, m.size + 1)
        fl = _flags(res[0], res[3], resolve_s, missed_factor, double_factor)
        for j, f in zip(m, fl, strict=True):
            flag[j] = ";".join(f)
    # renumber sequences 0, 1, ... in time order
    _, seq = np.unique(seq, return_inverse=True)
    out = {
        "sequence": seq.astype(np.int64),
        "i": idx,
        "tau_s": t,
        "tau_err_s": s,
        **cols,
        "flag": flag.astype(str) if t.size else np.zeros(0, dtype=str),
        "row": order[rows],
    }
    return out, rejected.tolist()
