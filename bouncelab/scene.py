"""Scene files (TOML): what `simulate`, `synth` and `budget` are asked to model.

A scene is a TOML file of sections (``[ball]``, ``[roughness]``, ...). Only the
sections present are modelled. Each library declares and validates the sections it
reads: the model's (``ball``, ``material``, ``roughness``, ``eccentricity``, ``air``,
``drop``, ``wear``; used by ``bouncelab simulate``) in :mod:`model.scene`, the
measurement's (``plate``, ``recording``, ``noise``, ``drops``; used by ``bouncelab
synth`` and ``budget``) in :mod:`acoustics.scene`, with the machinery of
:mod:`model.schema`. This module only reads the file and composes the two: an unknown
section or key, a wrong type or a value out of range is a :class:`SceneError` that
names the key (``[ball] radius_m: must be > 0, got -1``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from acoustics import scene as _measurement
from bouncelab.errors import SceneError
from model import scene as _model
from model.schema import validate_sections

__all__ = ["SECTIONS", "validate_scene", "load_scene"]

# Section name -> {key: model.schema.Key}: every section a scene file may hold.
SECTIONS = {**_model.SECTIONS, **_measurement.SECTIONS}


def validate_scene(raw: dict) -> dict[str, dict[str, Any]]:
    """Check a parsed TOML document against :data:`SECTIONS`; fill defaults.

    Returns a dict of the sections present, each a dict of all its keys (defaults
    filled in; keys whose default is ``None`` and which are absent are ``None``).
    """
    return validate_sections(raw, SECTIONS, checks=_model.CHECKS)


def load_scene(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read and validate a scene file; errors name the file and the key."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML ({exc})") from None
    try:
        return validate_scene(raw)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None
