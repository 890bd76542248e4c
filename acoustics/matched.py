"""Matched filter of the guided windows: a template learned from a chain's own impacts.

The guided test of :mod:`acoustics.guided` sums the squared prediction error ``e`` of an
AR model of the background over 0.25-1 ms: chi^2 with ``m`` degrees of freedom, ``m`` = 48
at 48 kHz for 1 ms. A soft onset whose energy is spread over a millisecond or more (a
Hertz contact exciting modes below 1 kHz, in a noise the AR model cannot predict) is
diluted among those ``m`` terms. Its waveform, however, is known: it is that of the
drop's loud impacts (same ball, same plate, same microphone), and a correlation with a
known waveform has one degree of freedom whatever its length.

:func:`build_template` averages the band-passed first milliseconds of a chain's cleanest
impacts (the loudest over their own lead-in, aligned on their sub-sample picks by a
windowed-sinc fractional shift, each of unit energy, signs aligned); :func:`scan` whitens
it with the window's AR prediction-error filter (the same filter that makes ``e``: if the
window holds ``background + a T(n - k)``, ``e`` holds ``white + a (A * T)(n - k)``) and
correlates it with ``e`` at every position of the window. The statistic is the normalised
correlation ``rho_k = <w, e_k> / (|w| |e_k|)`` over the template's length ``L``: for
``e`` white Gaussian of any variance (the background alone),
``t_k = rho_k sqrt((L - 1) / (1 - rho_k^2))`` has Student's t distribution with ``L - 1``
degrees of freedom, exactly (``rho^2`` is Beta(1/2, (L-1)/2) for a fixed unit vector). The
test is one-sided (an impact has the template's polarity); its false-alarm probability is
Bonferroni-corrected over the positions and the template lengths tried:
``P = min(1, n_lengths N_positions t_sf(max t, L - 1))``, conservative since neighbouring
positions are correlated. Normalising by ``|e_k|`` rather than by the background's power
keeps a loud transient that does not look like the template (a click, a burst) from
passing: only the shape counts.

References
----------
Kay, S. M., *Fundamentals of Statistical Signal Processing, Vol. II: Detection Theory*
(1998), Sec. 4.3 (the matched filter), 9.4 (pre-whitening in coloured noise) and 9.5
(the normalised correlation with unknown noise power, Student's t).
"""

from __future__ import annotations

import numpy as np
from scipy import special

__all__ = ["fractional_shift", "shift_taps", "build_template", "scan"]

MIN_BACKGROUND = 32  # least template positions in the lead-in to measure the background's
# inflation of the statistic (kappa) on
SINC_HALF = 8  # taps on either side of the windowed-sinc fractional shift (error < 1e-3
# of the amplitude below 0.4 fs)


def fractional_shift(x: np.ndarray, frac: float) -> np.ndarray:
    """Values of ``x`` at the sample positions ``n + frac`` (windowed-sinc interpolation).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Uniformly sampled signal.
    frac : float
        Shift in samples, in ``[0, 1)``.

    Returns
    -------
    ndarray, shape (n,)
        ``x(n + frac)``; the ``SINC_HALF`` samples at either end use zeros beyond ``x``.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.arange(200)
    >>> x = np.sin(2 * np.pi * 0.05 * n)
    >>> y = fractional_shift(x, 0.3)
    >>> bool(np.allclose(y[20:-20], np.sin(2 * np.pi * 0.05 * (n[20:-20] + 0.3)), atol=1e-3))
    True
    """
    h = shift_taps(frac)  # out[n] = sum_k x[n + k] h[k]
    # np.convolve flips its kernel: convolving with h[::-1] correlates with h
    return np.convolve(x, h[::-1], mode="same")


def shift_taps(frac):
    """The taps of :func:`fractional_shift`, a Hann-windowed sinc.

    ``h[k] = sinc(k - frac) cos^2(pi (k - frac) / (2 SINC_HALF + 2))`` for ``k = -SINC_HALF
    .. SINC_HALF``; ``frac`` a float (shape ``(2 SINC_HALF + 1,)``) or an array of shifts
    (one row of taps each).
    """
    k = np.arange(-SINC_HALF, SINC_HALF + 1, dtype=float)
    u = k - np.asarray(frac, dtype=float)[..., None]
    return np.sinc(u) * np.cos(0.5 * np.pi * u / (SINC_HALF + 1)) ** 2


def build_template(
    segments: list,
    fracs: list,
    lead: int,
    length: int,
    *,
    min_isolation: float,
    n_max: int,
) -> np.ndarray | None:
    """Average of the cleanest impacts' first ``length`` samples, or None (none clean).

    Parameters
    ----------
    segments : list of ndarray
        Band-passed samples around each candidate impact; the pick lies between samples
        ``lead`` and ``lead + 1`` of its segment, at ``lead + frac``. Each holds at least
        ``lead + length + SINC_HALF`` samples.
    fracs : list of float
        Sub-sample part of each pick, in ``[0, 1)``.
    lead : int
        Samples before the pick: the lead-in (from its start to 0.25 ms before the pick,
        ``lead // 20`` samples, is the impact's background).
    length : int
        Template length, samples.
    min_isolation : float
        Least ratio of a candidate's peak power over its first ``length`` samples to its
        lead-in's mean power (the previous impacts' ring-down plus the noise).
    n_max : int
        At most this many candidates (the most isolated) are averaged.

    Returns
    -------
    ndarray, shape (length,) or None
        Unit-energy template, ``template[i]`` at ``i`` samples after the pick.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> n = np.arange(300)
    >>> wave = lambda f: np.where(n >= 100 + f, np.sin(0.3 * (n - 100 - f)), 0.0)
    >>> segs = [wave(f) + 1e-3 * rng.normal(size=n.size) for f in (0.2, 0.7)]
    >>> tmpl = build_template(segs, [0.2, 0.7], 100, 50, min_isolation=100.0, n_max=4)
    >>> ref = np.sin(0.3 * np.arange(50))
    >>> bool(abs(tmpl @ ref / np.linalg.norm(ref)) > 0.99)
    True
    """
    cand = []
    guard = max(1, lead // 20)
    for seg, frac in zip(segments, fracs, strict=True):
        seg = np.asarray(seg, dtype=float)
        bg = float(np.mean(seg[: lead - guard] ** 2)) if lead - guard > 4 else 0.0
        body = seg[lead : lead + length + 1]
        peak = float(np.max(body**2)) if body.size else 0.0
        if not peak > 0 or not peak >= min_isolation * bg:
            continue
        q = peak / bg if bg > 0 else np.inf
        h = SINC_HALF
        w = fractional_shift(seg[lead - h : lead + length + h], frac)[h : h + length]
        nrm = float(np.linalg.norm(w))
        if nrm > 0:
            cand.append((q, w / nrm))
    if not cand:
        return None
    cand.sort(key=lambda c: -c[0])
    ref = cand[0][1]
    avg = np.zeros(length)
    for _, w in cand[:n_max]:
        avg += w if w @ ref >= 0 else -w
    nrm = float(np.linalg.norm(avg))
    return avg / nrm if nrm > 0 else None


def _t_stat(r, en, wn, L):
    """Student's t of the normalised correlations ``r / (wn sqrt(en))`` over ``L`` samples."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(en > 0, r / (wn * np.sqrt(en)), 0.0)
    rho = np.minimum(rho, 1.0 - 1e-12)
    return rho * np.sqrt((L - 1) / (1.0 - rho * rho))


def scan(
    e: np.ndarray,
    w_full: np.ndarray,
    k0: int,
    k1: int,
    lengths: tuple,
    *,
    n_background: int = 0,
    pfa_max: float = 1.0,
) -> tuple[float, int, int, float]:
    """Best matched-filter position of ``w_full``'s leading parts in ``e[k0:k1]``.

    Parameters
    ----------
    e : ndarray
        Prediction error of the window (white under the background alone).
    w_full : ndarray
        The template whitened by the same prediction-error filter, at least
        ``max(lengths)`` samples.
    k0, k1 : int
        First and last template start tested (indices into ``e``); ``e`` holds at least
        ``k1 + max(lengths)`` samples.
    lengths : tuple of int
        Template lengths tried (each >= 8 samples).
    n_background : int
        ``e[:n_background]`` holds the background alone (the window's lead-in): the mean
        of ``t^2`` over the template positions inside it, ``kappa`` (1 for white
        Gaussian ``e``), measures how much the actual background (its residual colour,
        the previous impact's ring-down) inflates the statistic; the window's ``t`` is
        divided by ``sqrt(max(1, kappa))``. A length with fewer than ``MIN_BACKGROUND``
        positions in the lead-in is not tried (0: no correction, every length tried).
    pfa_max : float
        Where the uncorrected probability already exceeds it, the correction (which can
        only raise it) is not computed: the returned probability is then a lower bound,
        above ``pfa_max`` all the same.

    Returns
    -------
    pfa, k, length, t : float, int, int, float
        False-alarm probability of the best position (Bonferroni over the positions and
        lengths), its start ``k`` in ``e``, its template length and Student's t (after
        the background's correction).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> w = np.sin(0.2 * np.arange(96)) * np.exp(-np.arange(96) / 60)
    >>> e = rng.normal(size=600)
    >>> e[300:396] += 0.5 * w / np.linalg.norm(w) * np.sqrt(96)
    >>> pfa, k, L, t = scan(e, w, 200, 400, (48, 96))
    >>> bool(pfa < 1e-3 and abs(k - 300) <= 2)
    True
    """
    n_pos = k1 - k0 + 1
    c = np.concatenate(([0.0], np.cumsum(e * e)))
    best = (np.inf, k0, lengths[0], -np.inf)
    r, l_prev = np.zeros(n_pos), 0
    for L in lengths:
        # the correlation over L samples: that over the previous length plus the part
        # of the template between the two (one full-length correlation in all)
        part = w_full[l_prev:L]
        r = r + np.correlate(e[k0 + l_prev : k1 + L], part, mode="valid")[:n_pos]
        l_prev = L
        w = w_full[:L]
        wn = float(np.linalg.norm(w))
        nb = n_background - L + 1  # template positions inside the lead-in
        if not wn > 0 or (n_background and nb < MIN_BACKGROUND):
            continue
        tw = _t_stat(r, c[k0 + L : k1 + L + 1] - c[k0 : k1 + 1], wn, L)
        j = int(np.argmax(tw))
        kappa = 1.0
        p_raw = len(lengths) * n_pos * float(special.stdtr(L - 1, -tw[j]))
        if n_background and p_raw <= pfa_max:
            rb = np.correlate(e[:n_background], w, mode="valid")
            tb = _t_stat(rb, c[L : n_background + 1] - c[:nb], wn, L)
            kappa = max(1.0, float(np.mean(tb * tb)))
        t = float(tw[j]) / np.sqrt(kappa)
        p = float(special.stdtr(L - 1, -t))  # one-sided: P(T >= t)
        if p < best[0]:
            best = (p, k0 + j, L, t)
    p, k, L, t = best
    return min(1.0, len(lengths) * n_pos * p), int(k), int(L), float(t)
