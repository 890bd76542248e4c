"""The scene sections the model reads, declared and validated here.

:func:`model.simulate.simulate_scene` reads ``[ball]``, ``[material]``, ``[roughness]``,
``[eccentricity]``, ``[air]``, ``[drop]`` and ``[wear]`` (absent = not modelled); they are
declared in :data:`SECTIONS` with their type, physical range and default (the machinery
is :mod:`model.schema`). :func:`validate_model_scene` checks a document holding only these
sections; ``bouncelab.scene`` composes them with the measurement sections of
:mod:`acoustics.scene` and runs :data:`CHECKS` on the result.
"""

from __future__ import annotations

from typing import Any

from model.constants import MAX_IMPACTS, V_MIN_MPS
from model.errors import SceneError
from model.schema import Key, positive, validate_sections

__all__ = ["SECTIONS", "CHECKS", "BALL_RADIUS_MIN_M", "check_ball", "validate_model_scene"]

# Section name -> {key: Key}. Keys are added here (and only here) as features grow.
SECTIONS: dict[str, dict[str, Key]] = {
    "ball": {
        # a ball between a micron and 10 m; mass up to 10 t; density at most 1e5 kg/m^3
        # (osmium has 2.26e4): outside these a value is a unit mistake
        "radius_m": positive(
            doc="ball radius (dumbbell: radius R~ of each of its spheres), 1e-6..10 m", hi=10.0
        ),
        "mass_kg": positive(None, "ball mass (or give density_kgpm3)"),
        "density_kgpm3": positive(None, "ball density (or give mass_kg)", hi=1e5),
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
        "youngs_modulus_Pa": positive(doc="ball Young's modulus"),
        "poisson_ratio": Key("float", lo=-1.0, hi=0.5, doc="ball Poisson ratio"),
        "plate_youngs_modulus_Pa": positive(None, "plate Young's modulus (default: rigid plate)"),
        "plate_poisson_ratio": Key("float", None, lo=-1.0, hi=0.5),
        "dissipative_A_s": Key(
            "float", None, lo=0.0, doc="dissipative constant A of Müller & Pöschel"
        ),
    },
    "roughness": {
        "n_asperities": Key("int", lo=1, hi=1e9, doc="number of asperities on the surface"),
        "asperity_radius_m": positive(doc="asperity radius rho (max radius if distributed)"),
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
        "v_min_mps": Key(
            "float", V_MIN_MPS, lo=0.0, lo_open=True, doc="stop below this rebound speed"
        ),
        "max_impacts": Key(
            "int", MAX_IMPACTS, lo=1, hi=1e8, doc="stop a drop after this many impacts"
        ),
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
}

BALL_RADIUS_MIN_M = 1e-6  # a micron: smaller grains are not balls bouncing in air


def check_ball(scene: dict) -> None:
    """Cross-key bounds of [ball]: a radius of at least a micron, a believable density."""
    ball = scene.get("ball")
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


CHECKS = (check_ball,)  # cross-key checks of the model's sections, run on a whole scene


def validate_model_scene(raw: dict) -> dict[str, dict[str, Any]]:
    """Check a document of the model's sections only (:data:`SECTIONS`); fill defaults.

    Raises
    ------
    SceneError
        Naming the section and key.
    """
    return validate_sections(raw, SECTIONS, checks=CHECKS)
