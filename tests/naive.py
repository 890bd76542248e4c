"""Naive, slow, obviously correct references of the detection kernels (as stumpy's naive.py).

Each function restates what a kernel computes in the plainest NumPy/SciPy/Python it
allows: sums written as sums (no running prefix sums, no unrolling), linear algebra by
``scipy.linalg.solve_toeplitz`` / ``numpy.linalg.lstsq``, filters by ``scipy.signal``.
``tests/test_stages.py`` checks the fast kernels against them.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg, signal, special

# ----------------------------------------------------------- acoustics.characteristic


def highpass_energy(x, sos, hop):
    """(y, e_hop, peak, n_top) of ``characteristic._hp_energy_kernel``."""
    x = np.asarray(x, dtype=float)
    y = signal.sosfilt(sos, x) if x.size else x.copy()
    nh = x.size // hop
    e_hop = np.array([np.sum(y[k * hop : (k + 1) * hop] ** 2) for k in range(nh)])
    a = np.abs(x)
    peak = float(a.max()) if a.size else 0.0
    # running peak before each sample; a "reset" where a sample exceeds it by > 0.1 %;
    # n_top counts, from the last reset on, the samples within 0.1 % of the running peak
    before = np.concatenate([[0.0], np.maximum.accumulate(a)[:-1]]) if a.size else a
    resets = np.flatnonzero(0.999 * a > before)
    first = int(resets[-1]) if resets.size else 0
    n_top = sum(1 for i in range(first, a.size) if a[i] >= 0.999 * before[i])
    return y, e_hop, peak, n_top


def noise_floor(e_hop, hop, n_frames, quantile, floor_min, frame_hops):
    """``characteristic.noise_floor``, one frame and one hop at a time."""
    nh = len(e_hop)
    frames = [e_hop[i : i + frame_hops] for i in range(0, nh, frame_hops)] or [np.zeros(0)]
    fr = [float(np.mean(f)) / hop if len(f) else 0.0 for f in frames]
    half = n_frames // 2
    rank = int(float(n_frames) * (100 * quantile) / 100.0)  # scipy.ndimage's rank
    fl = []
    for j in range(len(fr)):
        win = [fr[min(max(i, 0), len(fr) - 1)] for i in range(j - half, j - half + n_frames)]
        fl.append(max(sorted(win)[rank], floor_min * max(win), 1e-300))
    return np.array([fl[k // frame_hops] * hop for k in range(nh)])


def _mean(v):
    return sum(v) / len(v)


def _ar_fit(y, s0, s1, p):
    """Autocorrelation-method AR(p) coefficients of y[s0:s1] by a Toeplitz solve."""
    seg = np.asarray(y[s0:s1], dtype=float)
    r = np.array([seg[lag:] @ seg[: seg.size - lag] for lag in range(p + 1)])
    a = np.zeros(p + 1)
    if r[0] > 0:
        a[1:] = linalg.solve_toeplitz(r[:p], r[1 : p + 1])
    return a


def _errors2(y, n0, n1, a):
    p = a.size - 1
    return [(y[n] - sum(a[q] * y[n - q] for q in range(1, p + 1))) ** 2 for n in range(n0, n1)]


def prediction_error_power(y, e_hop, floor_hop, hop, nb, busy_ratio, p, upd, win):
    """(res, spike, spike_v) of ``characteristic._prediction_error_kernel``."""
    nh = len(e_hop)
    res = np.full(nh, -1.0)
    spike = np.zeros(nh, dtype=np.int64)
    spike_v = np.zeros(nh)
    fits = {}  # update point (hop) -> predictor fitted there
    for k in range(nb, nh):
        if _mean(e_hop[k - nb : k]) < busy_ratio * floor_hop[k]:
            continue
        k0 = k - k % upd
        if k0 not in fits:
            if k0 * hop - win < p:
                continue
            fits[k0] = _ar_fit(y, k0 * hop - win, k0 * hop, p)
        # the previous predictor counts only if fitted at the update point just before
        cur, old = fits[k0], fits.get(k0 - upd, np.zeros(p + 1))
        best = None
        for a in (cur, old):  # the current one on a tie
            e2 = _errors2(y, k * hop, (k + 1) * hop, a)
            s = sum(e2)
            if best is None or s < best[0]:
                i = int(np.argmax(e2)) if max(e2) > 0 else 0
                best = (s, max(max(e2), 0.0), k * hop + i)
        res[k], spike_v[k], spike[k] = best[0], best[1], best[2]
    return res, spike, spike_v


# ----------------------------------------------------------- acoustics.linear_prediction


def autocorrelation(y, s0, s1, p):
    return np.array([sum(y[i] * y[i - lag] for i in range(s0 + lag, s1)) for lag in range(p + 1)])


def levinson(r, p):
    """AR(p) coefficients by a dense least-squares solve of the normal equations."""
    R = np.array([[r[abs(i - j)] for j in range(p)] for i in range(p)])
    a = np.concatenate([[0.0], np.linalg.lstsq(R, r[1 : p + 1], rcond=None)[0]])
    return a, float(r[0] - a[1:] @ r[1 : p + 1])


def ar_least_squares(seg, p):
    """Autocorrelation-method AR(p) as a least-squares problem: predict every sample of
    the zero-padded window ``[0]*p + seg + [0]*p`` from the p before it."""
    z = np.concatenate([np.zeros(p), seg, np.zeros(p)])
    rows = np.array([[z[n - q] for q in range(1, p + 1)] for n in range(p, z.size)])
    a = np.linalg.lstsq(rows, z[p:], rcond=None)[0]
    return np.concatenate([[0.0], a])


def hop_error(y, n0, n1, a, a_prev):
    """(sum, max, argmax) of the squared errors with ``a``, then with ``a_prev``."""
    out = []
    for c in (a, a_prev):
        e2 = _errors2(y, n0, n1, c)
        i = int(np.argmax(e2)) if e2 and max(e2) > 0 else 0
        out += [sum(e2), max(e2 + [0.0]), n0 + i]
    return tuple(out)


# ----------------------------------------------------------- acoustics.trigger


def energy_trigger(e_hop, floor_hop, nf, nb, nr, ratio_min, snr_min, busy_ratio):
    nh = len(e_hop)
    back = [_mean(e_hop[k - nb : k]) if k >= nb else 0.0 for k in range(nh)]
    runs, cur = [], []
    for k in range(nb, nh - nf + 1):
        fwd = _mean(e_hop[k : k + nf])
        fl = floor_hop[k]
        ref = back[k] if back[k] < busy_ratio * fl else max(back[max(k - nr + 1, 0) : k + 1])
        d = fwd / (ref + fl)
        if d >= ratio_min and fwd >= snr_min * fl:
            cur.append((k, d, fwd))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    best = [max(run, key=lambda c: c[1]) for run in runs]  # max() keeps the first on ties
    return (
        np.array([b[0] for b in best], dtype=np.int64),
        np.array([b[1] for b in best]),
        np.array([b[2] for b in best]),
    )


def residual_trigger(res, spike, spike_v, floor_hop, nfr, nbr, ratio_min, snr_min):
    nh = len(res)
    runs, cur = [], []
    for k in range(nbr, nh - nfr + 1):
        ok = all(v >= 0 for v in res[k - nbr : k + nfr])
        d = rf = 0.0
        if ok:
            rf = _mean(res[k : k + nfr])
            d = rf / (_mean(res[k - nbr : k]) + floor_hop[k])
        if ok and d >= ratio_min and rf >= snr_min * floor_hop[k]:
            cur.append((k, d))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    best = [max(run, key=lambda c: c[1]) for run in runs]
    where = [spike[k + int(np.argmax(spike_v[k : k + nfr]))] for k, _ in best]
    return (
        np.array([b[0] for b in best], dtype=np.int64),
        np.array([b[1] for b in best]),
        np.array(where, dtype=np.int64),
    )


def gate_tail(cand, cpow, rc, rr, rw, rback, rpow, tail_hops):
    """Anchors: energy candidates and kept residual ones; the latest at or before each
    residual candidate (a kept residual one after an energy one at the same hop)."""
    anchors = [(int(c), 0, float(p)) for c, p in zip(cand, cpow, strict=True)]
    keep = []
    for i in range(len(rc)):
        before = [a for a in anchors if a[0] <= rc[i]]
        if before:
            t, _, pw = max(before)
            if rc[i] - t <= tail_hops and rback[i] <= pw:
                keep.append(i)
                anchors.append((int(rc[i]), 1 + i, float(rpow[i])))
    return rc[keep], rr[keep], rw[keep]


def suppress(k, power, min_gap):
    order = sorted(range(len(k)), key=lambda j: (-power[j], j))
    kept = []
    for j in order:
        if all(abs(int(k[j]) - int(k[i])) >= min_gap for i in kept):
            kept.append(j)
    return np.isin(np.arange(len(k)), kept)


# ----------------------------------------------------------- acoustics.changepoint


def aic_pick(y, lo, hi):
    n = hi - lo
    best, arg = np.inf, lo + n // 2
    for k in range(2, n - 2):
        v1 = max(np.var(y[lo : lo + k]), 1e-300)
        v2 = max(np.var(y[lo + k : hi]), 1e-300)
        a = k * np.log(v1) + (n - k - 1) * np.log(v2)
        if a < best:
            best, arg = a, lo + k
    return arg


def onset_model_fit(r, s0, s1, t0):
    """(rss, c1, c2, var_t0) by lstsq and the inverse of J^T J (Gauss-Newton)."""
    n = np.arange(s0, s1 + 1, dtype=float)
    seg = np.asarray(r[s0 : s1 + 1], dtype=float)
    u = n - t0
    on = u > 0
    if not on.any():
        return float(seg @ seg), 0.0, 0.0, 0.0
    cols = [u * on] if on.sum() < 2 else [u * on, u * u * on]
    A = np.array(cols).T
    c = np.linalg.lstsq(A, seg, rcond=None)[0]
    c1, c2 = float(c[0]), float(c[1]) if len(c) > 1 else 0.0
    res = seg - A @ c
    g = -(c1 + 2.0 * c2 * u) * on  # d model / d t0
    J = np.array([g] + cols).T
    JtJ = J.T @ J
    var_t0 = float(np.linalg.inv(JtJ)[0, 0]) if np.linalg.matrix_rank(JtJ) == J.shape[1] else 1e300
    return float(res @ res), c1, c2, var_t0


# ----------------------------------------------------------- acoustics.refine


def peak_amplitude(y, x, ons, na, clip):
    amp, clipped = [], []
    for j, o in enumerate(ons):
        a = max(int(o), 0)
        b = min(a + na, int(ons[j + 1]) if j + 1 < len(ons) else a + na, len(y))
        if b <= a:
            b = min(a + 1, len(y))
        amp.append(max([abs(v) for v in y[a:b]], default=0.0))
        clipped.append(int(clip > 0 and any(abs(v) >= clip for v in x[a:b])))
    return np.array(amp), np.array(clipped, dtype=np.int64)


def xcorr_delay(y, tmpl, starts, half, sig2):
    M = len(tmpl)
    tt = float(tmpl @ tmpl)
    dd = float(np.sum(np.diff(tmpl) ** 2))
    out_t, out_err = [], []
    for j, s0 in enumerate(starts):
        if s0 - half < 0 or s0 + half + M > len(y) or tt <= 0:
            out_t.append(np.nan)
            out_err.append(np.nan)
            continue
        c = np.array([tmpl @ y[s0 + lag : s0 + lag + M] for lag in range(-half, half + 1)])
        bl = int(np.argmax(c))
        delta = 0.0
        if 0 < bl < c.size - 1:
            den = c[bl - 1] - 2 * c[bl] + c[bl + 1]
            if den < 0:
                delta = 0.5 * (c[bl - 1] - c[bl + 1]) / den
        out_t.append(bl - half + delta)
        a = c[bl] / tt
        if a <= 0:
            out_err.append(np.nan)
            continue
        w = y[s0 + bl - half : s0 + bl - half + M]
        noise2 = sig2[j] + float(np.mean((w - a * tmpl) ** 2))
        out_err.append(math.sqrt(noise2 / (a * a * dd)))
    return np.array(out_t), np.array(out_err)


def refine_onset(y, x, na, prev, floor, clip, method, w_post, k_pre, p, lpc_len):
    """(t, err, amp0, flag) of ``refine._refine_kernel`` for one pick, written out plainly.

    The steps of the module docstring of :mod:`acoustics.refine`: the window, the tail
    predictor (a Toeplitz solve, then run forward on its own predictions), the first
    lobe above 4 sigma and ``refine.PRE_RING`` of the window's peak and its extremum, then the
    half-height crossing ("threshold") or the onset-model fit (``onset_model_fit`` on the
    same grid of t0 and the same parabola, "aic").
    """
    from acoustics.refine import PRE_RING as pre_ring

    n = len(y)
    sig2, flag = floor, 0
    g0 = max(na - k_pre - 2, 1)
    e0 = min(na + w_post, n - 1)
    r = np.array(y[g0 : e0 + 1], dtype=float)
    m = r.size
    pre_lo = max(g0 - lpc_len, prev + 4, 0)
    npre = g0 - pre_lo
    pre_pow = float(np.mean(y[pre_lo:g0] ** 2)) if npre > 0 else 0.0
    if method == 0 and npre >= 4 * p and pre_pow > 4 * sig2:
        a = _ar_fit(y, pre_lo, g0, p)
        ac = np.array([y[pre_lo + q : g0] @ y[pre_lo : g0 - q] for q in range(p + 1)])
        perr = ac[0] - a[1:] @ ac[1:]
        hist = list(y[g0 - p : g0])
        for i in range(m):
            hist.append(sum(a[q] * hist[-q] for q in range(1, p + 1)))
            r[i] = y[g0 + i] - hist[-1]
        sig2 = max(sig2, perr / npre)
        flag |= 2
    elif npre > 8 and pre_pow > sig2:
        sig2 = pre_pow
    sig = math.sqrt(sig2)
    ia = na - g0
    amax = float(np.abs(r[ia:]).max()) if ia < m else 0.0
    thr = max(pre_ring * amax, 4 * sig)
    start = max(ia - k_pre, 0)
    over = [i for i in range(start, m) if abs(r[i]) >= thr]
    if not over:
        return float(na), float(k_pre), amax, flag | 4
    i0 = over[0]
    sgn = 1.0 if r[i0] > 0 else -1.0
    ipk = i0
    while ipk + 1 < m and sgn * r[ipk + 1] > sgn * r[ipk]:
        ipk += 1
    if clip > 0:
        hits = [i for i in range(start, ipk + 1) if abs(x[g0 + i]) >= clip]
        if hits:
            if hits[0] - 1 < ipk:
                ipk = hits[0] - 1
                flag |= 1
        ipk = max(ipk, i0)
    if method == 1:
        level = 0.5 * sgn * r[ipk]
        # the run of samples at or above half height that ends at the extremum starts at ic
        below = [i for i in range(ipk) if sgn * r[i] < level]
        ic = below[-1] + 1 if below else 0
        if ic == 0:
            return float(g0), 1.0, amax, flag | 4
        v0, v1 = sgn * r[ic - 1], sgn * r[ic]
        slope = v1 - v0
        return g0 + ic - 1 + (level - v0) / slope, (sig / slope if slope > 0 else 1.0), amax, flag
    s0 = i0
    while s0 > 0 and abs(r[s0 - 1]) > 2 * sig:
        s0 -= 1
    s0 = max(s0 - k_pre, 0)
    s1 = min(ipk + 1 if not flag & 1 else ipk, m - 1)
    if s1 - s0 < 3:
        s1 = min(s0 + 3, m - 1)

    def rss(t0):
        return onset_model_fit(r, s0, s1, t0)[0]

    coarse = [s0 - 1.0 + 0.25 * g for g in range(int((s1 - s0 + 1.0) / 0.25) + 1)]
    bt = min(coarse, key=rss)  # min() keeps the first on ties, as the kernel
    fine = [bt - 0.3 + 0.05 * g for g in range(13)]
    rs = [rss(t) for t in fine]
    if min(rs) < rss(bt):
        bt = fine[int(np.argmin(rs))]
    gi = int(round((bt - fine[0]) / 0.05))
    if 0 < gi < 12 and abs(fine[gi] - bt) < 1e-9:
        den = rs[gi - 1] - 2 * rs[gi] + rs[gi + 1]
        if den > 0:
            bt += 0.5 * 0.05 * (rs[gi - 1] - rs[gi + 1]) / den
    res, _, _, vt = onset_model_fit(r, s0, s1, bt)
    npts = s1 - s0 + 1
    if npts > 3:
        sig2 = max(sig2, res / (npts - 3))
    e = math.sqrt(sig2 * vt) if vt < 1e299 else 1e300
    if e > npts:
        e, flag = float(npts), flag | 4
    return g0 + bt, e, amax, flag


# ----------------------------------------------------------- acoustics.guided


def first_pass_pfa(trigger_ratio, n_samples):
    """P(chi^2_n / n >= ratio): the survival function of scipy.stats' chi^2."""
    from scipy import stats

    return stats.chi2.sf(n_samples * np.maximum(trigger_ratio, 0.0), n_samples)


def predict(times, resolve_s):
    """``guided._predict`` with NumPy: median flight ratio of the last five, MAD of the
    last twenty log-ratios (0.05 below three), window 3 sigma, within [0.5 ms, 0.3 flight]."""
    t = np.asarray(times[-12:], dtype=float)
    d = np.diff(t)
    lr = np.log(d[1:] / d[:-1])
    if lr.size == 0:
        return None
    eps = math.exp(float(np.median(lr[-5:])))
    tail = lr[-20:]
    sig = 1.4826 * float(np.median(np.abs(tail - np.median(tail)))) if tail.size >= 3 else 0.05
    sig = max(sig, 0.01)
    flight = eps * d[-1]
    if flight < resolve_s:
        return None
    half = min(max(3.0 * sig * flight, 5e-4), 0.3 * flight)
    return times[-1] + flight, half, flight, eps


def window_statistic(y, f0, a0, b0, p_max, gap_max, scales, lag, trim):
    """The guided window test (``WindowSearch._test`` up to the decision) on ``y``:
    (order, largest statistic, its scale, false-alarm probability), or None."""
    gap = min(gap_max, (a0 - f0) // 3)
    p = min(p_max, (a0 - gap - f0) // 4)
    if p < 2 or f0 < p:
        return None
    a = _ar_fit(y, f0, a0 - gap, p)
    e2 = np.array(_errors2(y, f0, len(y), a))
    z = np.sort(e2)[: int(trim * e2.size)]
    trim_mean = special.chdtr(3, special.chdtri(1, 1 - trim)) / trim
    s2 = z.mean() / trim_mean
    k0, k1 = a0 - f0, b0 - f0 + lag
    best = (2.0, 0.0, scales[0])
    n_tests = len(scales) * (k1 - k0 + 1.0)
    for m in scales:
        s_max = max(float(np.sum(e2[k : k + m])) / s2 for k in range(k0, k1 + 1))
        pfa = min(1.0, n_tests * float(special.chdtrc(m, s_max)))
        if pfa < best[0]:
            best = (pfa, s_max, m)
    return p, best[1], best[2], best[0]


# ----------------------------------------------------------- acoustics.uncertainty


def apply_taps(y, h, half):
    """``uncertainty._apply_taps``: one sum per output, taps k = -half .. half in order."""
    n = len(y)
    out = np.array(y, dtype=float)
    for i in range(half, n - half):
        acc = 0.0
        for k in range(-half, half + 1):
            acc += h[k + half] * y[i - k]
        out[i] = acc
    return out


def sinc_taps(delta, half):
    """``uncertainty._sinc_taps``: Blackman-windowed sinc taps of a delay, summing to 1."""
    u = np.arange(-half, half + 1) - delta
    h = np.sinc(u) * (
        0.42 + 0.5 * np.cos(np.pi * u / (half + 1)) + 0.08 * np.cos(2 * np.pi * u / (half + 1))
    )
    return h / h.sum()


# ----------------------------------------------------------- acoustics.sequence


def first_arrivals(ch, t, a, alive, window_s=0.015, frac=0.5):
    """``sequence._first_arrivals`` as it was written in Python (before its kernel)."""
    ch = np.array(ch, dtype=np.int64)
    in_chain = np.zeros(len(t), dtype=bool)
    in_chain[ch] = True
    for q in range(ch.size):
        j = ch[q]
        w = window_s if q == 0 else min(window_s, 0.3 * (t[j] - t[ch[q - 1]]))
        k0 = np.searchsorted(t, t[j] - w, side="left")
        for k in range(k0, j):
            if alive[k] and not in_chain[k] and a[k] >= frac * a[j]:
                in_chain[j] = False
                in_chain[k] = True
                ch[q] = k
                break
    return ch


def sample_picks(y, trig, src, nb, nf, hop, last):
    """``onset._sample_picks``: the loop of ``BlockDetector.process`` as it was written."""
    n = len(y)
    ons, prev = [], []
    for j, k in enumerate(trig):
        lo = max(int(k - nb) * hop, 0, int(last) + 4)
        hi = min(int(k + nf) * hop, n)
        if src[j] >= 0:
            o = max(int(src[j]) - 1, lo)
        else:
            o = aic_pick(y, lo, hi) if hi - lo > 8 else k * hop
        prev.append(last)
        ons.append(o)
        last = o
    return np.array(ons, dtype=np.int64), np.array(prev, dtype=np.int64)


def next_member(t, used, tp, half):
    """``guided._next_member`` as it was written (numpy bounds, Python minimum)."""
    lo, hi = np.searchsorted(t, [tp - half, tp + half])
    cand = [j for j in range(lo, hi) if not used[j]]
    if not cand:
        return None
    return min(cand, key=lambda j: abs(t[j] - tp))


def levinson_recursion(r, p):
    """``linear_prediction._levinson`` as it was written (through a copy of ``a``)."""
    a = np.zeros(p + 1)
    tmp = np.zeros(p + 1)
    err = float(r[0])
    if err <= 0.0:
        return a, 0.0
    for i in range(1, p + 1):
        acc = float(r[i])
        for j in range(1, i):
            acc -= a[j] * r[i - j]
        k = acc / err
        for j in range(1, i):
            tmp[j] = a[j] - k * a[i - j]
        a[1:i] = tmp[1:i]
        a[i] = k
        err *= 1.0 - k * k
        if err <= 0.0:
            err = 1e-300
            break
    return a, err
