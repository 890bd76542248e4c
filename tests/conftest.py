"""Shared fixtures: a seeded random generator and the real recordings beside the checkout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_REAL = REPO.parent / "shared" / "real"


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every test is reproducible."""
    return np.random.default_rng(20261212)


@pytest.fixture
def real_dir() -> Path:
    """The folder of real recordings (../shared/real); skips when it is absent."""
    if not (SHARED_REAL / "SOURCES.md").exists():
        pytest.skip(f"real recordings not available at {SHARED_REAL} (only in CI / dev checkouts)")
    return SHARED_REAL
