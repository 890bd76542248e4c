"""Scene schema machinery: declared keys and their checks, at the bottom of the house.

A scene (the input of :func:`model.simulate.simulate_scene`,
:func:`acoustics.synth.synthesise_scene` and :mod:`acoustics.budget`) is a dict of
sections (``[ball]``, ``[plate]``, ...), each a dict of keys. Each library declares the
sections it reads as ``{section: {key: Key}}`` (:data:`model.scene.SECTIONS`,
:data:`acoustics.scene.SECTIONS`) and validates them with :func:`validate_sections`;
``bouncelab.scene`` only reads the TOML file and composes the declarations.

An unknown section or key, a wrong type or a value out of range is a
:class:`~model.errors.SceneError` that names the key (``[ball] radius_m: must be > 0,
got -1``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from model.errors import SceneError

__all__ = ["REQUIRED", "Key", "positive", "check_value", "validate_section", "validate_sections"]

REQUIRED = object()  # the default of a key that must be given


@dataclass(frozen=True)
class Key:
    """One scene key: its kind, default and allowed range.

    kind: "float", "int", "bool", "str", "range" (a number or a [lo, hi] pair of
    numbers, returned as a (lo, hi) tuple), "floats" (a list of numbers).
    lo / hi: inclusive bounds unless ``lo_open`` / ``hi_open``.
    """

    kind: str
    default: Any = REQUIRED
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    doc: str = ""


def positive(default=REQUIRED, doc="", hi=None) -> Key:
    """A float key that must be > 0 (and <= ``hi`` if given)."""
    return Key("float", default, lo=0.0, lo_open=True, hi=hi, doc=doc)


def _check_number(where: str, key: Key, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneError(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SceneError(f"{where}: must be finite, got {value!r}")
    if key.lo is not None and (value < key.lo or (key.lo_open and value == key.lo)):
        op = ">" if key.lo_open else ">="
        raise SceneError(f"{where}: must be {op} {key.lo:g}, got {value:g}")
    if key.hi is not None and (value > key.hi or (key.hi_open and value == key.hi)):
        op = "<" if key.hi_open else "<="
        raise SceneError(f"{where}: must be {op} {key.hi:g}, got {value:g}")
    return value


def check_value(section: str, name: str, key: Key, value):
    """``value`` of ``[section] name`` checked against ``key``; raises :class:`SceneError`."""
    where = f"[{section}] {name}"
    if key.kind == "float":
        return _check_number(where, key, value)
    if key.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{where}: must be an integer, got {value!r}")
        return int(_check_number(where, key, value))
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise SceneError(f"{where}: must be true or false, got {value!r}")
        return value
    if key.kind == "str":
        if not isinstance(value, str):
            raise SceneError(f"{where}: must be a string, got {value!r}")
        if key.choices and value not in key.choices:
            raise SceneError(f"{where}: must be one of {', '.join(key.choices)}, got {value!r}")
        return value
    if key.kind == "range":
        if isinstance(value, list):
            if len(value) != 2:
                raise SceneError(f"{where}: must be a number or [lo, hi], got {value!r}")
            lo, hi = (_check_number(where, key, v) for v in value)
            if hi < lo:
                raise SceneError(f"{where}: [lo, hi] needs lo <= hi, got {value!r}")
            return (lo, hi)
        v = _check_number(where, key, value)
        return (v, v)
    if key.kind == "floats":
        if not isinstance(value, list) or not value:
            raise SceneError(f"{where}: must be a non-empty list of numbers, got {value!r}")
        return [_check_number(where, key, v) for v in value]
    raise AssertionError(key.kind)


def validate_section(section: str, table, spec: Mapping[str, Key]) -> dict[str, Any]:
    """One section checked against its keys ``spec``; every key of ``spec`` filled in.

    Keys whose default is ``None`` and which are absent are ``None``; an absent key
    without a default (:data:`REQUIRED`) is an error.
    """
    if not isinstance(table, dict):
        raise SceneError(f"[{section}] must be a table")
    for name in table:
        if name not in spec:
            raise SceneError(f"[{section}] {name}: unknown key (known: {', '.join(sorted(spec))})")
    out = {}
    for name, key in spec.items():
        if name in table:
            out[name] = check_value(section, name, key, table[name])
        elif key.default is REQUIRED:
            raise SceneError(f"[{section}] {name}: required key is missing")
        else:
            out[name] = key.default
    return out


def validate_sections(
    raw: Mapping,
    sections: Mapping[str, Mapping[str, Key]],
    *,
    checks: Iterable[Callable[[dict], None]] = (),
) -> dict[str, dict[str, Any]]:
    """Check a parsed document against the declared ``sections``; fill defaults.

    Parameters
    ----------
    raw : mapping
        Section name -> table (a parsed TOML document).
    sections : mapping
        Section name -> {key: :class:`Key`}: every section a document may hold.
    checks : iterable of callables, optional
        Cross-key checks ``check(scene)`` run on the validated sections (each raises
        :class:`SceneError`).

    Returns
    -------
    dict
        The sections present, each a dict of all its keys (:func:`validate_section`).
    """
    scene: dict[str, dict[str, Any]] = {}
    for section, table in raw.items():
        if section not in sections:
            raise SceneError(f"unknown section [{section}] (known: {', '.join(sorted(sections))})")
        scene[section] = validate_section(section, table, sections[section])
    for check in checks:
        check(scene)
    return scene
