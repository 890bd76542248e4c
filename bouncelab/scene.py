"""Scene files (TOML): what `simulate`, `synth` and `budget` are asked to model.

A scene is a TOML file of sections (``[ball]``, ``[roughness]``, ...). Only the
sections present are modelled. Each section has a fixed set of keys, declared
here in :data:`SECTIONS` with their type, physical range and default; an unknown
section or key, a wrong type or a value out of range is a :class:`SceneError`
that names the key (``[ball] radius_m: must be > 0, got -1``).

The simulation side (``ball``, ``material``, ``roughness``, ``eccentricity``,
``air``, ``drop``) is used by ``bouncelab simulate``; the measurement side
(``plate``, ``recording``, ``noise``, ``drops``, ``wear``) by ``bouncelab synth``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bouncelab.errors import SceneError

REQUIRED = object()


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


def _positive(default=REQUIRED, doc="", hi=None):
    return Key("float", default, lo=0.0, lo_open=True, hi=hi, doc=doc)


# Section name -> {key: Key}. Commands may read sections that are absent: absent
# means "not modelled". Keys are added here (and only here) as features grow.
SECTIONS: dict[str, dict[str, Key]] = {
    "ball": {
        # a ball between a micron and 10 m; mass up to 10 t; density at most 1e5 kg/m^3
        # (osmium has 2.26e4): outside these a value is a unit mistake
        "radius_m": _positive(
            doc="ball radius (dumbbell: radius R~ of each of its spheres), 1e-6..10 m", hi=10.0
        ),
        "mass_kg": _positive(None, "ball mass (or give density_kgpm3)"),
        "density_kgpm3": _positive(None, "ball density (or give mass_kg)", hi=1e5),
        "beta": Key("float", None, lo=0.0, hi=1.0, doc="viscoelastic constant of Eq. (9), s^(1/5)"),
        "eps_t": Key(
            "float",
            1.0,
            lo=-1.0,
            hi=1.0,
            doc="microscopic tangential COR: paper v't = eps_t vt, rough v't = -eps_t vt",
        ),
        "contact": Key(
            "str",
            "paper",
            choices=("paper", "frictionless", "rough"),
            doc="contact law (model/impact.py): the seed's Eqs. (6)-(8), a purely normal "
            "impulse, or a rough contact reversing the tangential contact velocity",
        ),
    },
    "material": {
        "youngs_modulus_Pa": _positive(doc="ball Young's modulus"),
        "poisson_ratio": Key("float", lo=-1.0, hi=0.5, doc="ball Poisson ratio"),
        "plate_youngs_modulus_Pa": _positive(None, "plate Young's modulus (default: rigid plate)"),
        "plate_poisson_ratio": Key("float", None, lo=-1.0, hi=0.5),
        "dissipative_A_s": Key(
            "float", None, lo=0.0, doc="dissipative constant A of Müller & Pöschel"
        ),
    },
    "roughness": {
        "n_asperities": Key("int", lo=1, hi=1e9, doc="number of asperities on the surface"),
        "asperity_radius_m": _positive(doc="asperity radius rho (max radius if distributed)"),
        "radius_distribution": Key("str", "fixed", choices=("fixed", "uniform")),
        "model": Key("str", "statistical", choices=("explicit", "statistical")),
    },
    "eccentricity": {
        "L_over_R": Key(
            "float",
            lo=0.0,
            hi=1.0,
            hi_open=True,
            doc="centre distance of the two spheres over their radius",
        ),
    },
    "air": {
        "density_kgpm3": Key("float", 1.2, lo=0.0, hi=100.0),
        "viscosity_Pas": Key("float", 1.81e-5, lo=0.0, hi=1.0),
        "drag_coefficient": Key("float", 0.47, lo=0.0, hi=10.0, doc="quadratic drag C_d"),
    },
    "drop": {
        "height_m": Key(
            "range",
            lo=0.0,
            lo_open=True,
            hi=100.0,
            doc="release gap lowest point - plate, or [lo, hi] (uniform)",
        ),
        "count": Key("int", 1, lo=1, hi=1e7, doc="number of drops"),
        "v_min_mps": Key("float", 0.1, lo=0.0, lo_open=True, doc="stop below this rebound speed"),
        "max_impacts": Key("int", 10000, lo=1, hi=1e8, doc="stop a drop after this many impacts"),
        "horizontal_spread_m": Key(
            "float", 0.0, lo=0.0, hi=10.0, doc="release points uniform in a disc of this radius"
        ),
        "spin_radps": Key(
            "float", 0.0, lo=0.0, hi=1e5, doc="initial spin magnitude (uniformly random axis)"
        ),
    },
    # [wear] (used by simulate and, through it, synth and budget)
    "wear": {
        "beta_rate_per_impact": Key(
            "float", 0.0, lo=0.0, hi=1.0, doc="beta_n = beta0 (1 + rate n), n = impacts so far"
        ),
    },
    # --- measurement side (bouncelab synth) -------------------------------
    # Cross-key rules (list lengths, sensor inside the plate, FLAC subtypes, [drops] count
    # against [drop] count) are checked by acoustics.synth.check_measurement_scene.
    "plate": {
        "length_x_m": _positive(0.30, "plate side along x", hi=100.0),
        "length_y_m": _positive(0.30, "plate side along y", hi=100.0),
        "thickness_m": _positive(0.005, "plate thickness h", hi=1.0),
        "youngs_modulus_Pa": _positive(
            None, "plate E (default [material] plate_youngs_modulus_Pa, else steel 200 GPa)"
        ),
        "poisson_ratio": Key(
            "float",
            None,
            lo=-1.0,
            hi=0.5,
            hi_open=True,
            doc="plate nu (default [material] plate_poisson_ratio, else 0.29)",
        ),
        "density_kgpm3": _positive(None, "plate density (default steel 7850)", hi=1e5),
        "loss_factor": Key(
            "float",
            0.005,
            lo=0.0,
            lo_open=True,
            hi=1.0,
            doc="modal loss factor eta: amplitude decay time T = 2/(eta*omega)",
        ),
        "frequencies_Hz": Key(
            "floats",
            None,
            lo=0.0,
            lo_open=True,
            doc="explicit modal frequencies (else Kirchhoff modes of the plate)",
        ),
        "decay_times_s": Key(
            "floats",
            None,
            lo=0.0,
            lo_open=True,
            doc="amplitude e-folding times of the explicit modes (else from loss_factor)",
        ),
        "mode_amplitudes": Key(
            "floats", None, doc="sensor strain per unit impulse of the explicit modes, 1/(N s)"
        ),
        "max_modes": Key("int", 100, lo=1, hi=5000, doc="keep at most this many (lowest) modes"),
        "frequency_jitter": Key(
            "float",
            0.01,
            lo=0.0,
            hi=0.2,
            doc="relative detuning of the Kirchhoff modes (a real plate; "
            "0 = ideal plate, which refocuses impacts)",
        ),
        "sensor_x_m": Key(
            "floats",
            [0.0354],
            lo=0.0,
            doc="sensor x (one per sensor channel; default 5 cm from the corner)",
        ),
        "sensor_y_m": Key(
            "floats",
            [0.0354],
            lo=0.0,
            doc="sensor y (one per sensor channel; default 5 cm from the corner)",
        ),
        "drop_x_m": Key("float", None, lo=0.0, doc="release point x (default: plate centre)"),
        "drop_y_m": Key("float", None, lo=0.0, doc="release point y (default: plate centre)"),
        "wave_speed_mps": _positive(
            None,
            "flexural wave speed for the travel delay "
            "(default: from the plate at reference_frequency_Hz)",
            hi=1e5,
        ),
        "reference_frequency_Hz": _positive(
            5000.0, "frequency at which the flexural phase speed is evaluated", hi=1e6
        ),
        "field": Key(
            "str",
            "coherent",
            choices=("coherent", "modal"),
            doc="wave field at the sensor: 'coherent' (direct arrival at d/c, every "
            "mode starting in phase: sharp onset) or 'modal' (signed modal sum "
            "delayed by d/c; acoustics.synth)",
        ),
    },
    "recording": {
        "sample_rate_Hz": Key("int", 48000, lo=8000, hi=768000),
        "subtype": Key("str", "PCM_16", choices=("PCM_16", "PCM_24", "PCM_32", "FLOAT")),
        "format": Key("str", "WAV", choices=("WAV", "FLAC")),
        "channels": Key(
            "int",
            1,
            lo=1,
            hi=64,
            doc="channel c records sensor c; channels beyond the sensors are noise only",
        ),
        "gain": _positive(3e4, "full-scale units per unit bending strain at the sensor", hi=1e15),
        "clip_level": Key(
            "float",
            None,
            lo=0.0,
            lo_open=True,
            hi=1.0,
            doc="saturate at +-clip_level (full scale); absent: exceeding 1 is an error",
        ),
    },
    "noise": {
        "white_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="white noise RMS (full scale)"),
        "pink_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="1/f noise RMS"),
        "brown_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="1/f^2 (above 10 Hz) noise RMS"),
        "hum_Hz": Key("float", 50.0, lo=1.0, hi=1000.0, doc="mains frequency"),
        "hum_amplitude": Key("float", 0.0, lo=0.0, hi=1.0, doc="amplitude of the fundamental"),
        "hum_harmonics": Key("int", 3, lo=1, hi=50, doc="harmonics k = 1..n, amplitude / k"),
        "dc_offset": Key("float", 0.0, lo=-1.0, hi=1.0),
    },
    "drops": {
        "count": Key(
            "int",
            None,
            lo=1,
            hi=1e6,
            doc="number of drops recorded (sets [drop] count; must agree if both given)",
        ),
        "lead_in_s": Key("float", 0.05, lo=0.0, hi=3600.0, doc="recording start to first release"),
        "pause_s": Key(
            "float",
            1.0,
            lo=0.0,
            hi=3600.0,
            doc="last impact of a drop to the next release (fan, pick-up)",
        ),
        "tail_s": Key("float", 0.3, lo=0.0, hi=3600.0, doc="last impact to end of recording"),
        "pickup_noise_rms": Key(
            "float", 0.0, lo=0.0, hi=1.0, doc="RMS of the robot/fan noise burst in each pause"
        ),
        "pickup_duration_s": _positive(0.4, "length of the burst", hi=3600.0),
        "pickup_cutoff_Hz": _positive(2000.0, "corner of the burst's low-pass spectrum", hi=1e6),
    },
}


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


def _check(section: str, name: str, key: Key, value):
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


def validate_scene(raw: dict) -> dict[str, dict[str, Any]]:
    """Check a parsed TOML document against :data:`SECTIONS`; fill defaults.

    Returns a dict of the sections present, each a dict of all its keys (defaults
    filled in; keys whose default is ``None`` and which are absent are ``None``).
    """
    scene: dict[str, dict[str, Any]] = {}
    for section, table in raw.items():
        if section not in SECTIONS:
            raise SceneError(f"unknown section [{section}] (known: {', '.join(sorted(SECTIONS))})")
        if not isinstance(table, dict):
            raise SceneError(f"[{section}] must be a table")
        spec = SECTIONS[section]
        for name in table:
            if name not in spec:
                raise SceneError(
                    f"[{section}] {name}: unknown key (known: {', '.join(sorted(spec))})"
                )
        out = {}
        for name, key in spec.items():
            if name in table:
                out[name] = _check(section, name, key, table[name])
            elif key.default is REQUIRED:
                raise SceneError(f"[{section}] {name}: required key is missing")
            else:
                out[name] = key.default
        scene[section] = out
    _check_ball(scene.get("ball"))
    return scene


BALL_RADIUS_MIN_M = 1e-6  # a micron: smaller grains are not balls bouncing in air


def _check_ball(ball) -> None:
    """Cross-key bounds of [ball]: a radius of at least a micron, a believable density."""
    if ball is None:
        return
    r = ball["radius_m"]
    if r < BALL_RADIUS_MIN_M:
        raise SceneError(
            f"[ball] radius_m: must be >= {BALL_RADIUS_MIN_M:g} m (a micron), got {r:g}; "
            "the radius is in metres"
        )
    if ball.get("mass_kg") is not None:
        from model.drag import check_ball_density

        try:
            check_ball_density(mass_kg=ball["mass_kg"], radius_m=r)
        except ValueError as exc:
            raise SceneError(f"[ball] {exc}") from None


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
