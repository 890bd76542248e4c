"""Helpers shared by the API modules: scenes as paths or dicts, seeds, output plans."""

from __future__ import annotations

import copy
import os
from pathlib import Path

from model.errors import ParameterError

SEED_MAX = 2**63 - 1  # numpy's SeedSequence takes any integer >= 0; a 64-bit one is plenty


def scene_arg(scene, *, name: str = "scene") -> dict:
    """A validated scene from a TOML path or a dict (raw TOML tables or a validated scene).

    Raises
    ------
    SceneError
        A file that is missing or not valid, or a dict that breaks the schema.
    ParameterError
        Neither a path nor a dict.
    """
    from bouncelab.scene import load_scene, validate_scene

    if isinstance(scene, (str, os.PathLike)):
        return load_scene(scene)
    if not isinstance(scene, dict):
        raise ParameterError(
            f"{name}: give a scene file (path) or a dict of sections, got {type(scene).__name__}"
        )
    # a validated scene holds None for the optional keys it does not set and tuples for
    # lists: turn it back into TOML tables, so that validating it again is the identity
    raw = {
        s: {k: list(v) if isinstance(v, tuple) else v for k, v in t.items() if v is not None}
        if isinstance(t, dict)
        else t
        for s, t in copy.deepcopy(scene).items()
    }
    return validate_scene(raw)


def check_seed(seed, *, name: str = "seed") -> int:
    """``seed`` as an int in ``0 .. 2**63 - 1``; else a ParameterError naming ``name``."""
    if isinstance(seed, bool) or not isinstance(seed, (int,)) and not hasattr(seed, "__index__"):
        raise ParameterError(f"{name}: must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    if not 0 <= seed <= SEED_MAX:
        raise ParameterError(
            f"{name}: must be in 0..2**63-1 (a seed is an integer >= 0), got {seed}"
        )
    return seed


def out_path(path, *, name: str) -> Path:
    """``path`` as a Path; a ParameterError naming ``name`` when it is not a path."""
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"{name}: must be a file path, got {type(path).__name__}")
    return Path(path)
