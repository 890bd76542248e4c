"""Impact-speed bins of the error budgets: logarithmic edges and checked bin choices.

Both budgets summarise the errors of ε in bins of the pre-impact speed V: the scene
budget (:mod:`acoustics.budget`, bins from the scene's drop heights) and the recording
budget (:mod:`acoustics.recording_budget`, bins over the measured V range). This module
holds what the two share: the smallest bin that gets statistics, logarithmic edges, and
the check of a ``V_bins`` argument (a bin count or the edges in m/s).
"""

from __future__ import annotations

import numpy as np

from model.errors import ParameterError

MIN_PER_BIN = 5  # fewer values than this in a V bin give NaN statistics

__all__ = ["MIN_PER_BIN", "log_edges", "bin_count", "checked_edges"]


def log_edges(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` logarithmic bins from ``lo`` to ``hi`` (m/s): the ``n + 1`` edges.

    Examples
    --------
    >>> log_edges(0.1, 1.0, 2).round(4).tolist()
    [0.1, 0.3162, 1.0]
    """
    return np.geomspace(lo, hi, n + 1)


def bin_count(V_bins, *, max_bins: int) -> int | None:
    """The number of bins when ``V_bins`` is an integer (checked to lie in 1..max_bins).

    Returns None when ``V_bins`` is not an integer (bin edges, or None); ``bool`` is not
    an integer here.

    Raises
    ------
    ParameterError
        An integer outside ``1..max_bins``.

    Examples
    --------
    >>> bin_count(4, max_bins=100), bin_count([0.1, 1.0], max_bins=100)
    (4, None)
    """
    if isinstance(V_bins, int | np.integer) and not isinstance(V_bins, bool):
        if not 1 <= V_bins <= max_bins:
            raise ParameterError(f"V_bins: number of bins must be in 1..{max_bins}, got {V_bins}")
        return int(V_bins)
    return None


def checked_edges(V_bins) -> np.ndarray:
    """Bin edges given by the user, checked: at least two, >= 0, finite, increasing (m/s).

    Raises
    ------
    ParameterError
        Not numbers, fewer than two edges, or edges that are negative, non-finite or
        not strictly increasing.

    Examples
    --------
    >>> checked_edges([0.1, 0.5, 1.5]).tolist()
    [0.1, 0.5, 1.5]
    """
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
