"""Impact speeds from flight times: Eq. (2) without drag, or the exact flight with air drag.

The impact table (:func:`acoustics.sequence.impact_table`) turns each flight time
``dtau_s`` into the impact speed at its end and the launch speed at its start. Without
drag both are ``(g/2) dtau`` (seed paper Eq. (2)). A :class:`SpeedModel` with the ball's
mass and radius replaces them by the exact vertical flight with linear (Stokes) plus
quadratic (form) drag of :mod:`model.drag`; the 1-sigma errors of mass and radius, if
given, are propagated to ``V_err_mps`` and ``eps_err`` (first order, through the model
with each parameter at +1 sigma). :meth:`SpeedModel.hooks` gives the callables the
pipeline (:func:`acoustics.pipeline.analyse_recording`) takes and the ``speed_model``
line of the analysis summary.

References
----------
Seed paper Eq. (2) and Sec. 2.1 (air drag).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

from model.constants import G_MPS2
from model.errors import ParameterError

__all__ = ["NO_DRAG", "SpeedHooks", "SpeedModel", "speed_maps"]

NO_DRAG = "Eq. (2), no drag"  # the summary's speed_model without a drag model


class SpeedHooks(NamedTuple):
    """The speed model as the pipeline takes it (:meth:`SpeedModel.hooks`).

    Attributes
    ----------
    speed_from_dtau, launch_speed_from_dtau : callable or None
        ``dtau_s -> m/s``: impact speed at the end of a flight, launch speed at its
        start; None for Eq. (2).
    description : str
        The ``speed_model`` line of the summary.
    variants : list of (callable, callable)
        The pair with each parameter that has an error at +1 sigma.
    """

    speed_from_dtau: Callable | None
    launch_speed_from_dtau: Callable | None
    description: str
    variants: list


def speed_maps(
    *,
    mass_kg: float,
    radius_m: float,
    g_mps2: float,
    air_density_kgpm3: float | None = None,
    viscosity_Pas: float | None = None,
    drag_coefficient: float | None = None,
) -> tuple[Callable, Callable, str]:
    """``(speed_from_dtau, launch_speed_from_dtau, description)`` of a flight with drag.

    The exact vertical flight with linear + quadratic air drag
    (:func:`model.drag.flight_speed_maps`); air properties left None take the defaults
    of :func:`model.drag.drag_constants`.

    Raises
    ------
    ParameterError
        A parameter that is not a finite number in its range (named as in
        :func:`model.drag.drag_constants`).

    Examples
    --------
    >>> speed, launch, desc = speed_maps(mass_kg=0.0027, radius_m=0.02, g_mps2=9.81)
    >>> bool(speed(0.2) < 9.81 / 2 * 0.2 < launch(0.2))
    True
    """
    from model.drag import drag_constants, flight_speed_maps

    kw = {
        "air_density_kgpm3": air_density_kgpm3,
        "viscosity_Pas": viscosity_Pas,
        "drag_coefficient": drag_coefficient,
    }
    kw = {k: v for k, v in kw.items() if v is not None}
    k1, k2 = drag_constants(mass_kg=mass_kg, radius_m=radius_m, **kw)
    speed, launch = flight_speed_maps(k1=k1, k2=k2, g=g_mps2)
    desc = (
        f"flight with air drag (model/drag.py): mass {mass_kg:g} kg, radius {radius_m:g} m, "
        f"k1 = {k1:.6g} 1/s, k2 = {k2:.6g} 1/m"
    )
    return speed, launch, desc


_AIR = ("air_density_kgpm3", "air_viscosity_Pas", "drag_coefficient")


@dataclasses.dataclass(frozen=True)
class SpeedModel:
    """How flight times become impact speeds: Eq. (2), or a flight with air drag.

    All fields None (the default) is Eq. (2) without drag. Give ``ball_mass_kg`` and
    ``ball_radius_m`` for the drag model; the air properties left None take the values of
    :func:`model.drag.drag_constants` (dry air at 20 °C, a smooth sphere).

    Attributes
    ----------
    ball_mass_kg : float, optional
        Ball mass in kg (a ping-pong ball: 0.0027).
    ball_radius_m : float, optional
        Ball radius in m (a ping-pong ball: 0.02).
    air_density_kgpm3 : float, optional
        Air density in kg/m^3 (default 1.2).
    air_viscosity_Pas : float, optional
        Dynamic viscosity of air in Pa s (default 1.81e-5).
    drag_coefficient : float, optional
        Quadratic drag coefficient C_d (default 0.47).
    ball_mass_err_kg, ball_radius_err_m : float, optional
        1-sigma errors of mass and radius (>= 0), propagated to ``V_err_mps`` and
        ``eps_err``; they need the drag model.

    Examples
    --------
    >>> SpeedModel().hooks(g_mps2=9.81).description
    'Eq. (2), no drag'
    >>> ball = SpeedModel(ball_mass_kg=0.0027, ball_radius_m=0.02, ball_mass_err_kg=1e-4)
    >>> hooks = ball.hooks(g_mps2=9.81)
    >>> len(hooks.variants), round(float(hooks.speed_from_dtau(0.2)), 4)
    (1, 0.9778)
    """

    ball_mass_kg: float | None = None
    ball_radius_m: float | None = None
    air_density_kgpm3: float | None = None
    air_viscosity_Pas: float | None = None
    drag_coefficient: float | None = None
    ball_mass_err_kg: float | None = None
    ball_radius_err_m: float | None = None

    @property
    def drag(self) -> bool:
        """True when the model has air drag (mass and radius given)."""
        return self.ball_mass_kg is not None and self.ball_radius_m is not None

    @classmethod
    def from_drag(cls, drag: Mapping | None, drag_err: Mapping | None = None) -> SpeedModel:
        """The model of ``drag`` / ``drag_err`` in the form of :meth:`drag_kwargs`."""
        if drag is None:
            return cls()
        err = drag_err or {}
        return cls(
            ball_mass_kg=drag["mass_kg"],
            ball_radius_m=drag["radius_m"],
            air_density_kgpm3=drag.get("air_density_kgpm3"),
            air_viscosity_Pas=drag.get("viscosity_Pas"),
            drag_coefficient=drag.get("drag_coefficient"),
            ball_mass_err_kg=err.get("mass_kg"),
            ball_radius_err_m=err.get("radius_m"),
        )

    def drag_kwargs(self) -> dict | None:
        """The keyword arguments of :func:`speed_maps` (without ``g_mps2``), or None."""
        if not self.drag:
            return None
        return {
            "mass_kg": self.ball_mass_kg,
            "radius_m": self.ball_radius_m,
            "air_density_kgpm3": self.air_density_kgpm3,
            "viscosity_Pas": self.air_viscosity_Pas,
            "drag_coefficient": self.drag_coefficient,
        }

    def error_kwargs(self) -> dict | None:
        """The errors ``{"mass_kg": ..., "radius_m": ...}`` that are given, or None."""
        errs = {"mass_kg": self.ball_mass_err_kg, "radius_m": self.ball_radius_err_m}
        return {k: v for k, v in errs.items() if v is not None} or None

    def check(self, *, g_mps2: float = G_MPS2) -> None:
        """Check the model's parameters; nothing is built.

        Parameters
        ----------
        g_mps2 : float
            Gravitational acceleration in m/s^2.

        Raises
        ------
        ParameterError
            Air properties or errors without mass and radius, one of mass and radius
            alone, a value out of range, or a ball whose mean density points to a unit
            mistake (:func:`model.drag.check_ball_density`).
        """
        mass, radius = self.ball_mass_kg, self.ball_radius_m
        if mass is None and radius is None:
            given = [f"`{k}`" for k in _AIR if getattr(self, k) is not None]
            if given:
                raise ParameterError(f"{', '.join(given)} need `ball_mass_kg` and `ball_radius_m`")
        elif mass is None or radius is None:
            raise ParameterError(
                "the drag correction needs both `ball_mass_kg` and `ball_radius_m`"
            )
        else:
            self._check_ball(mass, radius, g_mps2)
        errs = {"mass": self.ball_mass_err_kg, "radius": self.ball_radius_err_m}
        if all(v is None for v in errs.values()):
            return
        if not self.drag:
            raise ParameterError(
                "`ball_mass_err_kg`/`ball_radius_err_m` need `ball_mass_kg` and `ball_radius_m`"
            )
        for k, e in errs.items():
            if e is None:
                continue
            unit = "kg" if k == "mass" else "m"
            if not (math.isfinite(e) and e >= 0):
                raise ParameterError(f"`ball_{k}_err_{unit}` must be >= 0, got {e!r}")
            moved = {"mass": mass, "radius": radius, k: getattr(self, f"ball_{k}_{unit}") + e}
            self._check_ball(moved["mass"], moved["radius"], g_mps2)

    def _check_ball(self, mass, radius, g_mps2) -> None:
        from model.drag import check_ball_density

        speed_maps(g_mps2=g_mps2, **{**self.drag_kwargs(), "mass_kg": mass, "radius_m": radius})
        try:
            check_ball_density(mass_kg=mass, radius_m=radius)
        except ParameterError as exc:
            raise ParameterError(
                f"`ball_mass_kg` {mass:g} `ball_radius_m` {radius:g}: {exc}"
            ) from None

    def hooks(self, *, g_mps2: float) -> SpeedHooks:
        """The callables of the pipeline and the summary's ``speed_model`` line.

        Parameters
        ----------
        g_mps2 : float
            Gravitational acceleration in m/s^2.

        Returns
        -------
        SpeedHooks
            ``(None, None, "Eq. (2), no drag", [])`` without drag.
        """
        if not self.drag:
            return SpeedHooks(None, None, NO_DRAG, [])
        drag = self.drag_kwargs()
        speed, launch, desc = speed_maps(g_mps2=g_mps2, **drag)
        errs = self.error_kwargs() or {}
        variants = [
            speed_maps(g_mps2=g_mps2, **{**drag, k: drag[k] + e})[:2] for k, e in errs.items()
        ]
        if errs:
            desc += (
                f"; V_err_mps and eps_err include the drag parameters' errors (mass "
                f"+-{errs.get('mass_kg', 0):g} kg, radius +-{errs.get('radius_m', 0):g} m, "
                "first order; common to all impacts)"
            )
        return SpeedHooks(speed, launch, desc, variants)
