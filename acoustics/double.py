"""Double contacts: a second, template-shaped onset 0.4-3.2 ms after an impact's pick.

A ball that touches the plate twice a few milliseconds apart makes one impact in the
table, timed at its FIRST contact (``tau_s``); this module flags it (column ``double``)
and says how much later the second contact came (``double_gap_s``).

The test is a template subtraction. The recording's impacts (the band-passed samples
``WIN_S`` after each pick, aligned on its sub-sample pick by
:func:`acoustics.matched.fractional_shift`) give a template ``T`` (their sign-aligned
mean, each of unit energy) and a subspace ``U`` of the ways they differ: the ``RANK``
leading right singular vectors of the ``N_TEMPLATE`` most isolated ones (peak at least
``ISOLATION_DB`` above their lead-in; an impact among them is tested against those
learned without it), plus ``T``'s derivative, ``n T'`` and ``n^2 T''``
(a sub-sample shift and a change of the contact's duration, which the loud impacts the
subspace is learned from do not span). Around each impact, the samples are whitened by an
AR(``ORDER``) prediction-error filter fitted on the lead-in before the pick (the noise
and the previous impacts' ring-down), the whitened subspace is fitted to the window by
least squares and removed, and the residual is tested for a copy of the whitened template
``T(n - d)`` at every lag ``d`` in ``GAP_S``: Student's ``t`` of its least-squares
amplitude, the noise power taken from the residual itself, ``dof = window - rank - 1``
(one-sided: a second contact has the first one's polarity).

The residual is not white at high SNR (a few % of template mismatch left by a loud
impact is far above the noise), so ``t`` is corrected twice before its probability is
read: each impact's ``t`` by its own level over all lags (``sqrt(max(1, median(t^2) /
0.4549))``, 0.4549 the median of chi^2_1: a second contact is a peak a few lags wide, the
median is the rest), then each lag's by the same ratio over the recording's impacts at
that lag (the mismatch of single impacts is at the same lags in every impact of a
recording, just after the first contact ends). The false-alarm probability is
``min(1, n_lags P(T_dof >= t))`` (Bonferroni over the lags); an impact is flagged
``double`` at ``pfa <= PFA``. Measured (``benchmarks/bench_detect_double.py``): nominal
1e-4 flags 0.3-0.4 % of single impacts on the stress generator, not 1e-4 (the corrections
are robust, not exact); precision 0.93-0.94, recall 0.29-0.50 of the doubles (0.46-0.77 at
a local SNR >= 20 dB), none of the real recordings' 233 single impacts.

References
----------
Kay, S. M., *Fundamentals of Statistical Signal Processing, Vol. II: Detection Theory*
(1998), Sec. 7.7 (the linear model, the detection of a signal in a subspace interference)
and 9.4 (pre-whitening).
"""

from __future__ import annotations

import numpy as np
from scipy import signal, special

from acoustics import matched
from acoustics.linear_prediction import _levinson

__all__ = ["GAP_S", "PFA", "double_contacts"]

GAP_S = (4e-4, 3.2e-3)  # second contact searched 0.4-3.2 ms after the pick
WIN_S = 4.5e-3  # the window fitted after the pick (the longest gap plus 1.3 ms of its onset)
LEAD_S = 5e-3  # the lead-in the whitening filter is fitted on
WARM_S = 0.02  # the band filter's warm-up before the lead-in
ORDER = 12  # whitening AR order
RANK = 8  # leading singular vectors of the impacts' differences in the subspace removed
N_TEMPLATE = 32  # most isolated impacts the template and subspace are learned from ...
ISOLATION_DB = 20.0  # ... whose peak is at least 20 dB above their lead-in
PFA = 1e-4  # flagged at false-alarm probability <= PFA
CHI2_1_MEDIAN = 0.4549  # median of chi^2 with one degree of freedom
CHUNK = 128  # impacts tested together


def _segments(read, n_samples, fs_Hz, tau_s, sos):
    """Aligned band-passed windows ``[pick - LEAD_S, pick + WIN_S)`` (NaN rows: no room).

    Each window is filtered from rest ``WARM_S`` before its lead-in and shifted by its
    pick's sub-sample part with the windowed sinc of
    :func:`acoustics.matched.fractional_shift` (all rows in one filter call and one sum)."""
    lead, win = round(LEAD_S * fs_Hz), round(WIN_S * fs_Hz)
    warm, h = round(WARM_S * fs_Hz), matched.SINC_HALF
    out = np.full((len(tau_s), lead + win), np.nan)
    n0 = np.floor(np.asarray(tau_s) * fs_Hz).astype(np.int64)
    lo = n0 - lead - warm - h
    ok = np.flatnonzero((lo >= 0) & (n0 + win + h + 1 <= n_samples))
    if ok.size == 0:
        return out, lead
    L = lead + warm + 2 * h + win + 1
    raw = np.stack([np.asarray(read(int(lo[j]), int(lo[j]) + L), dtype=np.float64) for j in ok])
    y = signal.sosfilt(sos, raw, axis=-1)[:, warm:]
    # out[n] = sum_k y[n + k] h[k], k = -h..h (fractional_shift's taps, a row per pick)
    taps = matched.shift_taps(np.asarray(tau_s)[ok] * fs_Hz - n0[ok])
    yw = np.lib.stride_tricks.sliding_window_view(y, 2 * h + 1, axis=-1)[:, : lead + win]
    out[ok] = np.einsum("mnk,mk->mn", yw, taps)
    return out, lead


def _learn_set(seg, lead):
    """Rows of ``seg`` the subspace is learned from (most isolated first) and their
    unit-energy, sign-aligned windows after the pick."""
    guard = max(1, lead // 20)
    ok = np.isfinite(seg[:, 0])
    s = np.where(ok[:, None], seg, 0.0)
    bg = np.mean(s[:, : lead - guard] ** 2, axis=1)
    pk = np.max(s[:, lead:] ** 2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(ok & (bg > 0), pk / bg, 0.0)
    idx = np.flatnonzero(q >= 10 ** (ISOLATION_DB / 10))
    idx = idx[np.argsort(-q[idx], kind="stable")][:N_TEMPLATE]
    W = s[idx, lead:]
    W = W / np.linalg.norm(W, axis=1, keepdims=True)
    if idx.size:
        W = W * np.where(W @ W[0] >= 0, 1.0, -1.0)[:, None]
    return idx, W


def _subspace(W, eig=None):
    """Template ``T`` (the mean of the rows of ``W``) and the subspace rows ``U`` (None:
    ``W`` empty): ``RANK`` leading right singular vectors, from the eigenvectors of the
    Gram matrix ``W W^T`` (``eig``: its ``eigh``, computed already), and ``T'``, ``n T'``,
    ``n^2 T''``."""
    if W.shape[0] == 0:
        return None, None
    T = W.mean(axis=0)
    T /= np.linalg.norm(T)
    lam, v = np.linalg.eigh(W @ W.T) if eig is None else eig
    keep = np.argsort(-lam, kind="stable")[:RANK]
    keep = keep[lam[keep] > 1e-12 * max(float(lam.max()), 1e-300)]
    vt = (v[:, keep].T @ W) / np.sqrt(lam[keep])[:, None]
    n = np.arange(T.size, dtype=float)
    dT = np.gradient(T)
    return T, np.vstack([vt, dT, n * dT, n * n * np.gradient(dT)])


def _t_by_lag(S, lead, FB, lags):
    """Student's t of the whitened template at each lag in each row's whitened residual.

    ``S``: rows of aligned samples (lead-in, then the window); ``FB``: the spectra
    (``rfft`` of length ``nf`` >= 2 windows) of the subspace rows and, last, of the
    template, shared by the rows. Returns ``(t, ok, dof)``: t per row and lag, the rows
    with a whitening filter (a lead-in not all zero), the degrees of freedom. The delayed
    templates are never formed: their products with the residual and with the subspace's
    orthonormal rows are correlations (one FFT each), their energies a cumulative sum."""
    guard = max(1, lead // 20)
    m, win = S.shape[0], S.shape[1] - lead
    bg = S[:, : lead - guard]
    ac = np.stack(
        [np.einsum("ij,ij->i", bg[:, q:], bg[:, : bg.shape[1] - q]) for q in range(ORDER + 1)],
        axis=1,
    )
    ok = ac[:, 0] > 0
    A = np.zeros((m, ORDER + 1))
    A[:, 0] = 1.0
    for i in np.flatnonzero(ok):
        A[i, 1:] = -_levinson(ac[i], ORDER)[0][1:]
    nf = 2 * (FB.shape[1] - 1)
    n_e = 1 << int(S.shape[1] + ORDER).bit_length()
    # the FIR filters A from rest as products of spectra (no wrap-around: nf, n_e long enough)
    e = np.fft.irfft(np.fft.rfft(S, n_e, axis=-1) * np.fft.rfft(A, n_e, axis=-1), n_e, axis=-1)
    e = e[:, lead : S.shape[1]]  # whitened samples after the pick
    B = np.fft.irfft(FB[None] * np.fft.rfft(A, nf, axis=-1)[:, None], nf, axis=-1)[..., :win]
    Q, _ = np.linalg.qr(np.swapaxes(B[:, :-1], 1, 2))  # (m, win, k): orthonormal columns
    r = e - np.einsum("mwk,mk->mw", Q, np.einsum("mwk,mw->mk", Q, e))
    tw = B[:, -1]
    # corr[:, k, d] = sum_n tw[n - d] v_k[n] for v = the columns of Q, then r
    V = np.fft.rfft(np.concatenate([np.swapaxes(Q, 1, 2), r[:, None]], axis=1), nf, axis=-1)
    W = np.conj(np.fft.rfft(tw, nf, axis=-1))[:, None]
    corr = np.fft.irfft(V * W, nf, axis=-1)[..., lags]
    c2 = np.cumsum(tw * tw, axis=-1)
    nt2 = c2[:, win - 1 - lags] - np.sum(corr[:, :-1] ** 2, axis=1)  # delayed template, removed
    c = corr[:, -1] / np.sqrt(np.maximum(nt2, 1e-300))
    dof = win - Q.shape[2] - 1
    rss = np.maximum(np.einsum("mw,mw->m", r, r)[:, None] - c * c, 1e-300)
    return c / np.sqrt(rss / dof), ok, dof


def double_contacts(
    read, n_samples: int, fs_Hz: float, tau_s: np.ndarray, sos: np.ndarray, *, pfa: float = PFA
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which impacts have a second contact ``GAP_S`` after their pick, and when.

    Parameters
    ----------
    read : callable
        ``read(lo, hi)``: samples ``lo..hi-1`` of the analysed channel.
    n_samples : int
        Samples in the channel.
    fs_Hz : float
        Sample rate, Hz.
    tau_s : ndarray
        The impacts' picks (first contacts), s.
    sos : ndarray
        The detector's band filter (second-order sections).
    pfa : float
        False-alarm probability at which an impact is flagged.

    Returns
    -------
    double : ndarray of bool
        Flagged impacts.
    gap_s : ndarray
        Second contact minus pick, s (NaN where not flagged).
    p : ndarray
        The test's false-alarm probability (NaN: not tested: no room, no template).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import signal
    >>> fs, rng = 48000.0, np.random.default_rng(0)
    >>> n = np.arange(int(2.0 * fs))
    >>> ring = lambda t0, a: np.where(n >= t0 * fs, a * np.sin(2 * np.pi * 3000
    ...     * (n / fs - t0)) * np.exp(-(n / fs - t0) / 4e-3), 0.0)
    >>> taus = 0.1 + 0.1 * np.arange(18)
    >>> x = 1e-4 * rng.normal(size=n.size) + sum(ring(t, 1.0) for t in taus)
    >>> x += ring(taus[9] + 1.5e-3, 0.4)
    >>> sos = signal.butter(4, 1000.0, "high", fs=fs, output="sos")
    >>> dbl, gap, p = double_contacts(lambda a, b: x[a:b], x.size, fs, taus, sos)
    >>> np.flatnonzero(dbl).tolist(), bool(abs(gap[9] - 1.5e-3) < 5e-5)
    ([9], True)
    """
    tau_s = np.asarray(tau_s, dtype=float)
    m = tau_s.size
    dbl, gap, p = np.zeros(m, dtype=bool), np.full(m, np.nan), np.full(m, np.nan)
    if m == 0:
        return dbl, gap, p
    seg, lead = _segments(read, n_samples, fs_Hz, tau_s, sos)
    idx, W = _learn_set(seg, lead)
    T0, U0 = _subspace(W)
    if T0 is None:
        return dbl, gap, p
    lags = np.arange(round(GAP_S[0] * fs_Hz), round(GAP_S[1] * fs_Hz) + 1)
    nf = 1 << int(2 * (seg.shape[1] - lead) - 1).bit_length()
    FB0 = np.fft.rfft(np.vstack([U0, T0]), nf, axis=-1)
    valid = np.flatnonzero(np.isfinite(seg[:, 0]))
    rows, ts, dofs = [], [], []

    def test(jj, FB):
        t, ok, dof = _t_by_lag(seg[jj], lead, FB, lags)
        rows.extend(jj[ok])
        ts.extend(t[ok])
        dofs.extend([dof] * int(ok.sum()))

    # an impact is never tested against a subspace learned from itself (its own second
    # contact would be in it): those the subspace is learned from one by one ...
    loo = valid[np.isin(valid, idx)]
    if idx.size > 1 and loo.size:
        # the Gram matrices without each of them, decomposed in one call
        G = W @ W.T
        keep = [np.flatnonzero(idx != j) for j in loo]
        eigs = np.linalg.eigh(np.stack([G[np.ix_(q, q)] for q in keep]))
    for i, j in enumerate(loo):
        T, U = (None, None)
        if idx.size > 1:
            T, U = _subspace(W[idx != j], (eigs[0][i], eigs[1][i]))
        if T is not None:
            test(np.array([j]), np.fft.rfft(np.vstack([U, T]), nf, axis=-1))
    # ... the others together (in chunks: bounded memory)
    rest = valid[~np.isin(valid, idx)]
    for k in range(0, rest.size, CHUNK):
        test(rest[k : k + CHUNK], FB0)
    if not rows:
        return dbl, gap, p
    order = np.argsort(rows, kind="stable")
    rows, ts, dofs = np.array(rows)[order], [ts[i] for i in order], np.array(dofs)[order]
    # each impact's t by its own level over the lags (robust: the median)
    tt = np.array(ts)
    tt /= np.sqrt(np.maximum(1.0, np.median(tt * tt, axis=1) / CHI2_1_MEDIAN))[:, None]
    tt /= np.sqrt(np.maximum(1.0, np.median(tt * tt, axis=0) / CHI2_1_MEDIAN))  # each lag's
    k = np.argmax(tt, axis=1)
    tmax = tt[np.arange(len(rows)), k]
    p[rows] = np.minimum(1.0, lags.size * special.stdtr(dofs, -tmax))
    dbl[rows] = p[rows] <= pfa
    gap[rows] = np.where(dbl[rows], lags[k] / fs_Hz, np.nan)
    return dbl, gap, p
