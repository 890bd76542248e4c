"""Tests of acoustics/budget_bins.py: the speed bins both error budgets share."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

import acoustics.budget_bins
from acoustics.budget_bins import bin_count, checked_edges, log_edges
from model.errors import ParameterError


def test_doctests():
    res = doctest.testmod(acoustics.budget_bins)
    assert res.attempted >= 3 and res.failed == 0


def test_log_edges_are_geometric():
    e = log_edges(0.05, 1.6, 5)
    assert e.size == 6 and e[0] == pytest.approx(0.05) and e[-1] == pytest.approx(1.6)
    np.testing.assert_allclose(e[1:] / e[:-1], (1.6 / 0.05) ** 0.2, rtol=1e-12)


@pytest.mark.parametrize(
    ("V_bins", "expected"),
    [(1, 1), (100, 100), (np.int64(7), 7), ([0.1, 1.0], None), (None, None), (True, None)],
)
def test_bin_count_good(V_bins, expected):
    assert bin_count(V_bins, max_bins=100) == expected


@pytest.mark.parametrize("V_bins", [0, -3, 101])
def test_bin_count_bad(V_bins):
    with pytest.raises(ParameterError, match=r"1\.\.100"):
        bin_count(V_bins, max_bins=100)


@pytest.mark.parametrize(
    ("V_bins", "ok"),
    [
        ([0.0, 0.5, 1.0], True),
        ((0.1, 2.0), True),
        ([0.5], False),
        ([1.0, 0.5], False),
        ([0.1, 0.1, 0.2], False),
        ([-0.1, 0.5], False),
        ([0.1, np.inf], False),
        ([[0.1, 0.2], [0.3, 0.4]], False),
        ("fast", False),
        (None, False),
    ],
)
def test_checked_edges_bad_beside_good(V_bins, ok):
    if ok:
        np.testing.assert_array_equal(checked_edges(V_bins), np.asarray(V_bins, dtype=float))
    else:
        with pytest.raises(ParameterError, match="V_bins"):
            checked_edges(V_bins)
