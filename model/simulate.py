"""Simulate the drops a scene describes: one row per impact (``bouncelab simulate``).

What is modelled follows the sections present in the scene (absent = not modelled):

==================  ==========================================================
sections            particle and engine
==================  ==========================================================
(none optional)     perfect sphere, event-driven (model/bounce.py); closed-form
                    ballistic flights
``[roughness]``     rough sphere (model/rough.py: explicit asperities or the
                    statistical contact model, ``model`` key)
``[eccentricity]``  dumbbell of two spheres of radius ``[ball] radius_m`` at
                    centre distance ``L_over_R * radius_m`` (model/bodies.py)
``[air]``           air drag ``a = g - k1 v - k2 abs(v) v`` (model/drag.py) in the
                    flights, RK4 (sphere and dumbbell)
``[wear]``          ``beta_n = beta0 (1 + beta_rate_per_impact n)``, ``n`` the
                    impacts so far in the run (over all drops)
==================  ==========================================================

``[roughness]`` together with ``[eccentricity]``: a dumbbell whose two spheres are rough.
Flights and contact times are those of the smooth dumbbell; at each impact the contact
point of the sphere touched moves to its rough contact (model/bounce.py). An explicit
rough *sphere* without drag runs in model/rough_bounce.py (exact asperity timing).

Mass: ``[ball] mass_kg``, or ``density_kgpm3`` times the body's volume (for a dumbbell
the exact volume of the union). ``beta``: ``[ball] beta`` if given, else from
``[material]`` (``model.cor.beta_from_material``, needs ``dissipative_A_s``), else the
paper's 0.0467.

Contact law: ``[ball] contact`` (model/impact.py): "paper" (default; the seed's
Eqs. (6)–(8), tangential contact velocity kept, ``eps_t = 1``), "frictionless" (purely
normal impulse) or "rough" (tangential contact velocity reversed and scaled by
``[ball] eps_t``). The kinetic energy change of each impact, ``P.(v + v')/2`` in J,
is the column ``dT_J`` of the returned table (not in :data:`COLUMNS`, what the CLI
writes, so the "paper" output is unchanged): non-zero for "paper" even with ``eps_n = 1``.

Drops: release heights (gap between the body's lowest point and the plate) uniform in
``[drop] height_m``; release points uniform in a disc of radius
``horizontal_spread_m`` about the origin; orientation uniform on SO(3); spin of
magnitude ``spin_radps`` about a uniformly random axis; released at rest.

References
----------
Seed paper Sec. 2.1 (the experiment), 2.3 (the simulations), Eqs. (1), (4)–(9).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from model.bodies import Dumbbell, Sphere
from model.bounce import (
    C_ASP,
    C_BETA,
    C_DT,
    C_E3,
    C_EPSN,
    C_P,
    C_PART,
    C_T,
    C_V,
    C_VN,
    C_VNP,
    C_VP,
    C_W,
    C_WP,
    C_X,
    C_Y,
    C_ZC,
    G_MPS2,
    initial_states,
    simulate_drops,
)
from model.cor import BETA_DEFAULT, beta_from_material
from model.errors import ParameterError, SceneError
from model.rough import ExplicitRoughSphere, StatisticalRoughSphere

COLUMNS = (
    "sequence",
    "i",
    "t_s",
    "x_m",
    "y_m",
    "V_mps",
    "Vpost_mps",
    "eps",
    "part",
    "Vn_mps",
    "Vpost_n_mps",
    "eps_n",
    "Omega_x_radps",
    "Omega_y_radps",
    "Omega_z_radps",
    "Omega_post_x_radps",
    "Omega_post_y_radps",
    "Omega_post_z_radps",
    "impulse_Ns",
    "zc_m",
    "beta",
    "axis_z",
    "asperity",
)


def scene_mass_kg(scene: dict, volume_m3: float) -> float:
    """Mass from ``[ball] mass_kg`` or ``density_kgpm3`` (exactly one must be given)."""
    ball = scene["ball"]
    m, rho = ball.get("mass_kg"), ball.get("density_kgpm3")
    if (m is None) == (rho is None):
        raise SceneError("[ball]: give exactly one of mass_kg or density_kgpm3")
    return float(m) if m is not None else float(rho) * volume_m3


def scene_beta(scene: dict, *, mass_kg: float) -> float:
    """beta of Eq. (9): ``[ball] beta``, else from ``[material]``, else 0.0467."""
    ball = scene["ball"]
    if ball.get("beta") is not None:
        return float(ball["beta"])
    mat = scene.get("material")
    if mat is None:
        return BETA_DEFAULT
    if mat.get("dissipative_A_s") is None:
        raise SceneError("[material] dissipative_A_s: needed to compute beta (or give [ball] beta)")
    kw = {}
    if mat.get("plate_youngs_modulus_Pa") is not None:
        kw["plate_youngs_modulus_Pa"] = mat["plate_youngs_modulus_Pa"]
    if mat.get("plate_poisson_ratio") is not None:
        kw["plate_poisson_ratio"] = mat["plate_poisson_ratio"]
    beta = beta_from_material(
        radius_m=ball["radius_m"],
        mass_kg=mass_kg,
        youngs_modulus_Pa=mat["youngs_modulus_Pa"],
        poisson_ratio=mat["poisson_ratio"],
        dissipative_A_s=mat["dissipative_A_s"],
        **kw,
    )
    if not (0.0 <= beta <= 1.0):
        raise SceneError(
            f"[material]: gives beta = {beta:.4g}, outside [0, 1] s^(1/5) m^(-1/5); "
            "check the units of youngs_modulus_Pa and dissipative_A_s"
        )
    return beta


def scene_body(scene: dict):
    """The rigid body of the scene: a Sphere, or a Dumbbell with ``[eccentricity]``."""
    if "ball" not in scene:
        raise SceneError("[ball]: section is missing (radius_m and mass_kg or density_kgpm3)")
    R = scene["ball"]["radius_m"]
    if "eccentricity" in scene:
        q = scene["eccentricity"]["L_over_R"]
        probe = Dumbbell(R, L_over_R=q, mass_kg=1.0)
        return Dumbbell(R, L_over_R=q, mass_kg=scene_mass_kg(scene, probe.volume_m3))
    return Sphere(R, mass_kg=scene_mass_kg(scene, 4.0 * math.pi * R**3 / 3.0))


def scene_drag(scene: dict, *, mass_kg: float, radius_m: float):
    """(k1, k2) of ``[air]`` or (0, 0) without it."""
    air = scene.get("air")
    if air is None:
        return 0.0, 0.0
    from model.drag import drag_constants

    return drag_constants(
        mass_kg=mass_kg,
        radius_m=radius_m,
        air_density_kgpm3=air["density_kgpm3"],
        viscosity_Pas=air["viscosity_Pas"],
        drag_coefficient=air["drag_coefficient"],
    )


def _frame(rows, idx):
    V = -rows[:, C_V + 2]
    Vp = rows[:, C_VP + 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.where(V > 0, Vp / np.where(V > 0, V, 1.0), np.nan)
    i = np.ones(len(idx), dtype=np.int64)
    if len(idx):
        starts = np.r_[0, np.flatnonzero(np.diff(idx)) + 1]
        counts = np.diff(np.r_[starts, len(idx)])
        i = np.arange(len(idx)) - np.repeat(starts, counts) + 1
    return pd.DataFrame(
        {
            "sequence": idx,
            "i": i,
            "t_s": rows[:, C_T],
            "x_m": rows[:, C_X],
            "y_m": rows[:, C_Y],
            "V_mps": V,
            "Vpost_mps": Vp,
            "eps": eps,
            "part": rows[:, C_PART].astype(np.int64),
            "Vn_mps": rows[:, C_VN],
            "Vpost_n_mps": rows[:, C_VNP],
            "eps_n": rows[:, C_EPSN],
            "Omega_x_radps": rows[:, C_W],
            "Omega_y_radps": rows[:, C_W + 1],
            "Omega_z_radps": rows[:, C_W + 2],
            "Omega_post_x_radps": rows[:, C_WP],
            "Omega_post_y_radps": rows[:, C_WP + 1],
            "Omega_post_z_radps": rows[:, C_WP + 2],
            "impulse_Ns": rows[:, C_P + 2],
            "zc_m": rows[:, C_ZC],
            "beta": rows[:, C_BETA],
            "axis_z": rows[:, C_E3 + 2],
            "asperity": rows[:, C_ASP].astype(np.int64),
            "dT_J": rows[:, C_DT],
        }
    )


def simulate_scene(scene: dict, *, rng, progress=None) -> pd.DataFrame:
    """Simulate the drops of a validated scene; one row per impact.

    Parameters
    ----------
    scene : dict
        Validated by :func:`model.scene.validate_model_scene` (or read from a file by
        ``bouncelab.scene.load_scene``): sections ball, material, roughness,
        eccentricity, air, drop, wear (:data:`model.scene.SECTIONS`; absent = not
        modelled).
    rng : numpy.random.Generator or int
        Source of all randomness (release states, rough contacts).
    progress : callable, optional
        ``progress(drops_done, impacts_so_far)``, called after each drop.

    Returns
    -------
    impacts : pandas.DataFrame
        Columns ``sequence`` (drop, from 0), ``i`` (impact in the drop, from 1), ``t_s``
        (time since the release of that drop), ``x_m, y_m`` (contact point on the plate,
        relative to the nominal release point), ``V_mps`` (pre-impact downward normal
        speed of the centre of mass), ``Vpost_mps`` (post-impact upward normal speed),
        ``eps`` (Eq. (1): ``Vpost/V``; NaN if ``V <= 0``), ``part`` (sphere 0/1 of a
        dumbbell, 0 for a sphere), ``Vn_mps,
        Vpost_n_mps`` (normal speeds of the contact point), ``eps_n`` (Eq. (9)),
        ``Omega_*_radps, Omega_post_*_radps``, ``impulse_Ns`` (normal impulse),
        ``zc_m`` (centre-of-mass height at the impact), ``beta``, ``axis_z`` (z
        component of the symmetry axis), ``asperity`` (index of the asperity touched;
        -1 none or the bare central sphere, -2 a statistical contact). The list of
        drop end reasons (``model.bounce.STATUS_NAMES``) is in ``attrs["drop_status"]``,
        the contact law in ``attrs["contact"]``. ``dT_J``: the kinetic energy change of
        the impact, ``P.(v + v')/2`` in J (not in :data:`COLUMNS`, the columns
        ``bouncelab simulate`` writes, so that the "paper" output is unchanged).

    Raises
    ------
    SceneError
        Missing or inconsistent scene sections.

    References
    ----------
    Seed paper Sec. 2.3; module docstring.
    """
    rng = np.random.default_rng(rng)
    if "drop" not in scene:
        raise SceneError("[drop]: section is missing (at least height_m)")
    body = scene_body(scene)
    density = body.mass_kg / body.volume_m3
    if not (1.0 <= density <= 1e5):
        raise SceneError(
            f"[ball]: mass and radius give a mean density of {density:.3g} kg/m^3, "
            "outside [1, 1e5]; check the units of mass_kg / radius_m"
        )
    beta = scene_beta(scene, mass_kg=body.mass_kg)
    drop = scene["drop"]
    wear = scene.get("wear") or {}
    rate = float(wear.get("beta_rate_per_impact", 0.0) or 0.0)
    k1, k2 = scene_drag(scene, mass_kg=body.mass_kg, radius_m=body.radius_m)
    contact = scene["ball"].get("contact", "paper")
    eps_t = scene["ball"].get("eps_t", 1.0)  # 1: each law's natural limit (model/impact.py)
    roughness = scene_roughness(scene, rng=rng)
    pos, rot, om = initial_states(
        body,
        n_drops=drop["count"],
        height_m=drop["height_m"],
        rng=rng,
        horizontal_spread_m=drop["horizontal_spread_m"],
        spin_radps=drop["spin_radps"],
    )
    common = dict(
        positions_m=pos,
        rotations=rot,
        omegas_radps=om,
        beta=beta,
        beta_rate_per_impact=rate,
        eps_t=eps_t,
        contact=contact,
        g_mps2=G_MPS2,
        v_min_mps=drop["v_min_mps"],
        max_impacts=drop["max_impacts"],
        rng=rng,
        progress=progress,
    )
    if isinstance(roughness, ExplicitRoughSphere) and isinstance(body, Sphere) and not (k1 or k2):
        # the exact explicit-asperity engine (it has no drag: with drag the general engine
        # puts the rough contact on the smooth contact time). Imported here because
        # model/rough_bounce.py imports model/bounce.py, as this module does.
        from model.rough_bounce import simulate_rough_drops

        rows, idx, status = simulate_rough_drops(roughness, mass_kg=body.mass_kg, **common)
    else:
        rows, idx, status = simulate_drops(
            body, k1_per_s=k1, k2_per_m=k2, roughness=roughness, **common
        )
    df = _frame(rows, idx)
    df.attrs["drop_status"] = status
    df.attrs["contact"] = contact
    return df


def scene_roughness(scene: dict, *, rng):
    """The ``[roughness]`` model (statistical or explicit rough sphere) or None."""
    rough = scene.get("roughness")
    if rough is None:
        return None
    R = scene["ball"]["radius_m"]
    try:
        if rough["model"] == "statistical":
            if rough.get("radius_distribution", "fixed") != "fixed":
                raise SceneError(
                    "[roughness] radius_distribution: the statistical model needs "
                    "equal asperity radii ('fixed'); use model = 'explicit'"
                )
            return StatisticalRoughSphere(
                R, n_asperities=rough["n_asperities"], asperity_radius_m=rough["asperity_radius_m"]
            )
        return ExplicitRoughSphere(
            R,
            n_asperities=rough["n_asperities"],
            asperity_radius_m=rough["asperity_radius_m"],
            radius_distribution=rough["radius_distribution"],
            rng=rng,
        )
    except SceneError:
        raise
    except ParameterError as exc:
        raise SceneError(f"[roughness]: {exc}") from None
