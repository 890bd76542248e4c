"""Checks of command-line numbers and of a run's resources, shared by every command.

* argparse ``type=`` helpers that refuse NaN, inf and out-of-range values with a message
  naming the bound (:func:`finite`, :func:`seed`);
* estimates of memory and disk against what the machine has (:func:`check_memory`,
  :func:`available_memory_bytes`), refused up front with the estimate and how to make the
  run smaller.
"""

from __future__ import annotations

import argparse
import math
import os

from bouncelab.errors import ParameterError, ResourceError
from bouncelab.outputs import _human

MEMORY_SHARE = 0.8  # a run may plan to use at most 80 % of the memory available now


def finite(lo: float | None = None, hi: float | None = None, *, lo_open=False, why=""):
    """An argparse ``type``: a finite float within ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``).

    Examples
    --------
    >>> finite(0, lo_open=True)("2.5")
    2.5
    >>> finite(0, lo_open=True)("nan")
    Traceback (most recent call last):
    argparse.ArgumentTypeError: must be a finite number, got 'nan'
    """

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        tail = f" ({why})" if why else ""
        if lo is not None and (x < lo or (lo_open and x == lo)):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if lo_open else '>='} {lo:g}{tail}, got {x:g}"
            )
        if hi is not None and x > hi:
            raise argparse.ArgumentTypeError(f"must be <= {hi:g}{tail}, got {x:g}")
        return x

    parse.__name__ = "number"
    return parse


def seed(text: str) -> int:
    """An argparse ``type``: a random seed, an integer in [0, 2**63)."""
    try:
        s = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, got {text!r}") from None
    if not 0 <= s < 2**63:
        raise argparse.ArgumentTypeError(f"a seed is an integer in [0, 2^63), got {s}")
    return s


def count(lo: int = 1, hi: int | None = None, *, why=""):
    """An argparse ``type``: an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            try:
                x = float(text)
            except ValueError:
                x = math.nan
            if not (math.isfinite(x) and x == int(x)):
                raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
            n = int(x)
        tail = f" ({why})" if why else ""
        if n < lo or (hi is not None and n > hi):
            rng = f">= {lo}" if hi is None else f"in {lo}..{hi:g}"
            raise argparse.ArgumentTypeError(f"must be {rng}{tail}, got {n}")
        return n

    parse.__name__ = "integer"
    return parse


def available_memory_bytes() -> int:
    """Memory available to a new allocation now (Linux ``MemAvailable``, else physical)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 1 << 34


def check_memory(nbytes: float, what: str, *, smaller: str) -> None:
    """Refuse a run whose planned arrays (``nbytes``) exceed the memory available.

    ``what`` says what the estimate counts (``"4e7 impacts x 20 columns x 8 B"``),
    ``smaller`` which parameter to reduce.
    """
    avail = available_memory_bytes()
    if nbytes > MEMORY_SHARE * avail:
        raise ResourceError(
            f"would need ~{_human(nbytes)} of memory ({what}) but {_human(avail)} is "
            f"available; {smaller}"
        )


def check_finite_table(df, *, what: str) -> None:
    """Refuse a result table holding +-inf (NaN is an empty cell: "undefined", allowed)."""
    import numpy as np

    num = df.select_dtypes(include="number")
    if num.size and np.isinf(num.to_numpy(dtype=float)).any():
        cols = [c for c in num.columns if np.isinf(num[c].to_numpy(dtype=float)).any()]
        raise ParameterError(
            f"{what} has infinite values in {cols}; nothing was written (check the "
            "input's units and parameters)"
        )


def check_finite_values(values: dict, *, what: str) -> None:
    """Refuse results (name -> number) of which one is NaN or inf; nothing is written."""
    bad = [k for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise ParameterError(f"{what}: {', '.join(bad)} not finite; nothing was written")


def check_simulation_size(scene: dict, *, drops_option: str = "[drop] count") -> int:
    """Estimate the memory of simulating ``scene`` and refuse it up front if too large.

    A pilot of two drops (at most 2000 impacts each, its own fixed seed) measures the
    impacts per drop and the bytes per row; the estimate is ``count`` x that (x 3 for the
    copies pandas makes) plus the engine's per-drop buffer of ``max_impacts`` rows.
    Returns the estimated number of impacts.
    """
    import copy

    import numpy as np

    from model.simulate import simulate_scene

    if "drop" not in scene:
        return 0  # the simulation refuses it with its own message
    drop = scene["drop"]
    pilot = copy.deepcopy(scene)
    n_pilot = min(int(drop["count"]), 2)
    pilot["drop"]["count"] = n_pilot
    pilot["drop"]["max_impacts"] = min(int(drop["max_impacts"]), 2000)
    df = simulate_scene(pilot, rng=np.random.default_rng(12345))
    capped = "max_impacts" in (df.attrs.get("drop_status") or [])
    per_drop = drop["max_impacts"] if capped else max(len(df) / max(n_pilot, 1), 1.0)
    row_bytes = float(df.memory_usage(deep=True).sum()) / max(len(df), 1)
    n_impacts = int(min(per_drop, drop["max_impacts"]) * drop["count"])
    from model.bounce import NCOL

    # the engine's per-drop buffer (max_impacts x NCOL) and its uniform draws (x 2), filled
    need = 3.0 * n_impacts * row_bytes + drop["max_impacts"] * (NCOL + 2) * 8.0
    check_memory(
        need,
        f"~{n_impacts:.3g} impacts x {len(df.columns)} columns",
        smaller=f"lower {drops_option} or [drop] max_impacts",
    )
    return n_impacts
