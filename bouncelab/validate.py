"""Checks of command-line numbers and of a run's resources, shared by every command.

* checks of parsed options that refuse NaN, inf and out-of-range values with a message
  naming the option, the bound and its reason (:func:`check_number`, :func:`check_options`);
* estimates of memory and disk against what the machine has (:func:`check_memory`,
  :func:`available_memory_bytes`), refused up front with the estimate and how to make the
  run smaller.
"""

from __future__ import annotations

import math
import os

from bouncelab.errors import ParameterError, ResourceError
from bouncelab.outputs import _human

MEMORY_SHARE = 0.8  # a run may plan to use at most 80 % of the memory available now


def check_number(option: str, x, lo=None, hi=None, *, lo_open=False, why="") -> None:
    """Refuse a number that is NaN, inf or outside ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``).

    The message names the option, the bound and (``why``) its reason.

    Examples
    --------
    >>> check_number("--g", 9.81, 0, 1e3, lo_open=True)
    >>> check_number("--snr-min", float("nan"), 0, lo_open=True)
    Traceback (most recent call last):
    model.errors.ParameterError: --snr-min: must be a finite number, got nan
    """
    if x is None:
        return
    if not math.isfinite(x):
        raise ParameterError(f"{option}: must be a finite number, got {x}")
    tail = f" ({why})" if why else ""
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ParameterError(
            f"{option}: must be {'>' if lo_open else '>='} {lo:g}{tail}, got {x:g}"
        )
    if hi is not None and x > hi:
        raise ParameterError(f"{option}: must be <= {hi:g}{tail}, got {x:g}")


def check_options(args, bounds: dict) -> None:
    """:func:`check_number` on every option ``dest -> (lo, hi, lo_open, why)`` of ``args``."""
    for dest, (lo, hi, lo_open, why) in bounds.items():
        flag = "--" + dest.replace("_", "-")
        check_number(flag, getattr(args, dest, None), lo, hi, lo_open=lo_open, why=why)


SEED_BOUNDS = {"seed": (0, 2**63 - 1, False, "a seed is an integer >= 0")}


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
