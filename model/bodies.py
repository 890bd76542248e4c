"""Rigid bodies that bounce: the perfect sphere and the eccentric "dumbbell" particle.

Both are solids of uniform density. Positions are relative to the centre of mass;
the body frame is the principal-axis frame, axis 3 the symmetry axis. The plate is
the plane ``z = 0`` with the normal ``+z``; "lowest point" means lowest along ``-z``.

Dumbbell (seed paper Sec. 2.3.2, Fig. 7)
----------------------------------------
The union of two identical spheres of radius ``a`` (the paper's R̃) whose centres
sit at ``+-(L/2) e3`` (``0 <= L < 2a``), so the centre of mass is the origin by
symmetry. Derived here (the paper only states the shape):

*Lens.* The two spheres overlap in a lens, symmetric about the plane ``z = 0``; each
half is a spherical cap of height ``h = a - L/2``. Slicing a cap into discs of radius
``rho(s)^2 = s (2a - s)`` at depth ``s`` below the cap's pole (``s in [0, h]``, the
disc at height ``z = h - s`` above the mid-plane), with a disc of mass ``dm`` having
``I_zz = dm rho^2/2`` and ``I_xx = dm (rho^2/4 + z^2)`` about the centre of mass,
gives per unit density

    V_cap    = pi h^2 (3a - h) / 3,
    I_zz,cap = (pi/2) (4 a^2 h^3/3 - a h^4 + h^5/5),
    I_xx,cap = pi (a^2 h^3/3 - a h^4/12 + h^5/60).

*Union* = two spheres minus the lens (two caps). A sphere has ``V_s = 4 pi a^3/3`` and
``I_s = (8 pi/15) a^5`` about its own centre, plus ``V_s (L/2)^2`` about the
perpendicular axes through the origin (parallel axes). Per unit density,

    V      = 2 V_s - 2 V_cap,
    I_par  = 2 I_s - 2 I_zz,cap                      (about e3),
    I_perp = 2 (I_s + V_s L^2/4) - 2 I_xx,cap        (about e1, e2),

and the inertia for a mass ``M`` is ``M/V`` times these. Limits (tested):
``L -> 0`` gives one sphere, ``I = (2/5) M a^2``; ``L -> 2a`` two touching spheres,
``I_par = (2/5) M a^2``, ``I_perp = (7/5) M a^2``. tests/test_bodies.py checks the
formulas by Monte Carlo integration to ~1e-3.

*Support / lowest point.* The support distance of the union along a unit direction
``u`` is ``s(u) = max_k (c_k . u) + a``: the lowest point is on the sphere whose centre
is lowest, at ``r = c_k - a e_z``. Hence ``a <= s <= a + L/2`` for every orientation:
these are the extent bounds the bouncing engine brackets contacts with.

Size convention: a scene's ``[ball] radius_m`` is the radius ``a = R̃`` of each of the
two spheres (the paper's parameterisation ``L/R̃``), not a volume-equivalent radius.
The mass is ``mass_kg`` if given (then the density is ``M / V``) or ``density * V``.

References
----------
Seed paper Sec. 2.3.2, Fig. 7; Sec. 2.2 for the sphere.
"""

from __future__ import annotations

import math

import numpy as np

from model.errors import ParameterError


def _positive(name, value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ParameterError(f"{name}: must be finite and > 0, got {value!r}")
    return x


def _mass_from(volume_m3, mass_kg, density_kgpm3):
    if (mass_kg is None) == (density_kgpm3 is None):
        raise ParameterError("give exactly one of mass_kg or density_kgpm3")
    if mass_kg is not None:
        return _positive("mass_kg", mass_kg)
    return _positive("density_kgpm3", density_kgpm3) * volume_m3


def cap_moments(a, h):
    """Volume and moments of a spherical cap per unit density (see module docstring).

    Parameters
    ----------
    a : float
        Sphere radius, m.
    h : float
        Cap height, m, ``0 <= h <= a``.

    Returns
    -------
    volume, I_zz, I_xx : float
        ``V_cap`` (m^3) and the second moments (m^5) about the cap's symmetry axis and
        about an axis perpendicular to it through the cap's base centre.
    """
    volume = math.pi * h * h * (3.0 * a - h) / 3.0
    I_zz = 0.5 * math.pi * h**3 * (4.0 * a * a / 3.0 - a * h + h * h / 5.0)
    I_xx = math.pi * h**3 * (a * a / 3.0 - a * h / 12.0 + h * h / 60.0)
    return volume, I_zz, I_xx


def dumbbell_geometry(radius_m, L_m):
    """Exact volume and principal second moments (per unit density) of the dumbbell.

    Parameters
    ----------
    radius_m : float
        Radius ``a`` of each sphere, m.
    L_m : float
        Distance of the two centres, m, ``0 <= L < 2a``.

    Returns
    -------
    volume_m3, I_par_m5, I_perp_m5 : float
        Volume and the second moments about the symmetry axis and a perpendicular
        axis through the centre of mass (multiply by the density for kg m^2).

    References
    ----------
    Seed paper Sec. 2.3.2; derivation in the module docstring.
    """
    a = _positive("radius_m", radius_m)
    L = float(L_m)
    if not (math.isfinite(L) and 0.0 <= L < 2.0 * a):
        raise ParameterError(
            f"L_m: the centre distance must be in [0, 2 radius) = [0, {2 * a:g}) m, got {L_m!r}"
        )
    c = 0.5 * L
    h = a - c
    Vs = 4.0 * math.pi * a**3 / 3.0
    Is = 8.0 * math.pi * a**5 / 15.0
    Vc, Izc, Ixc = cap_moments(a, h)
    volume = 2.0 * Vs - 2.0 * Vc
    I_par = 2.0 * Is - 2.0 * Izc
    I_perp = 2.0 * (Is + Vs * c * c) - 2.0 * Ixc
    return volume, I_par, I_perp


class RigidBody:
    """Common interface of the bouncing bodies.

    Attributes
    ----------
    radius_m : float
        Radius of the sphere(s) the body is made of, m.
    mass_kg, volume_m3 : float
    inertia_body_kgm2 : ndarray, shape (3, 3)
        Inertia tensor about the centre of mass in the principal (body) frame.
    centres_body_m : ndarray, shape (n_parts, 3)
        Centres of the spheres in the body frame.
    """

    radius_m: float
    mass_kg: float
    volume_m3: float
    inertia_body_kgm2: np.ndarray
    centres_body_m: np.ndarray

    @property
    def n_parts(self):
        """Number of spheres the body is the union of."""
        return len(self.centres_body_m)

    @property
    def I_par_kgm2(self):
        """Moment of inertia about the symmetry axis e3, kg m^2."""
        return float(self.inertia_body_kgm2[2, 2])

    @property
    def I_perp_kgm2(self):
        """Moment of inertia about an axis perpendicular to e3, kg m^2."""
        return float(self.inertia_body_kgm2[0, 0])

    @property
    def principal_axes(self):
        """Principal axes as columns, body frame (the identity: the body frame is principal)."""
        return np.eye(3)

    @property
    def extent_min_m(self):
        """Smallest distance of a support plane from the centre of mass, m."""
        return self.radius_m

    @property
    def extent_max_m(self):
        """Largest distance of a support plane from the centre of mass, m."""
        return self.radius_m + float(np.max(np.linalg.norm(self.centres_body_m, axis=1)))

    def inertia_world(self, rot):
        """World-frame inertia tensor ``R J R^T`` for ``rot`` = world-from-body (3, 3)."""
        rot = np.asarray(rot, dtype=float)
        return rot @ self.inertia_body_kgm2 @ rot.T

    def support(self, rot, direction=(0.0, 0.0, -1.0)):
        """Support distance ``s(u) = max_k c_k.u + a`` of the body along ``direction``, m.

        Parameters
        ----------
        rot : array_like, shape (3, 3)
            Orientation, world-from-body rotation matrix.
        direction : array_like, shape (3,)
            Direction (normalised here); default ``-z``, towards the plate.
        """
        u = np.asarray(direction, dtype=float)
        u = u / np.linalg.norm(u)
        c = np.asarray(rot, dtype=float) @ self.centres_body_m.T  # (3, n)
        return float(np.max(u @ c) + self.radius_m)

    def lowest_point(self, rot):
        """Lowest point of the body (along ``-z``) at orientation ``rot``.

        Returns
        -------
        r_world : ndarray, shape (3,)
            Lowest point relative to the centre of mass, world frame, m.
        part : int
            Index of the sphere it lies on (the lower centre; ties give the first).
        """
        c = np.asarray(rot, dtype=float) @ self.centres_body_m.T
        part = int(np.argmin(c[2]))
        r = c[:, part].copy()
        r[2] -= self.radius_m
        return r, part


class Sphere(RigidBody):
    """A perfect solid sphere of uniform density.

    Parameters
    ----------
    radius_m : float
        Radius, m.
    mass_kg, density_kgpm3 : float, optional
        Exactly one of them.

    References
    ----------
    Seed paper Sec. 2.2 (``J = (2/5) M R^2``).
    """

    def __init__(self, radius_m, *, mass_kg=None, density_kgpm3=None):
        self.radius_m = _positive("radius_m", radius_m)
        self.volume_m3 = 4.0 * math.pi * self.radius_m**3 / 3.0
        self.mass_kg = _mass_from(self.volume_m3, mass_kg, density_kgpm3)
        self.inertia_body_kgm2 = np.eye(3) * 0.4 * self.mass_kg * self.radius_m**2
        self.centres_body_m = np.zeros((1, 3))
        self.L_m = 0.0

    def __repr__(self):
        return f"Sphere(radius_m={self.radius_m:g}, mass_kg={self.mass_kg:g})"


class Dumbbell(RigidBody):
    """Union of two identical spheres of radius ``a`` at centre distance ``L`` (Fig. 7).

    Parameters
    ----------
    radius_m : float
        Radius ``a`` (the paper's R̃) of each sphere, m.
    L_m : float, optional
        Centre distance, m, ``0 <= L < 2a``. Give this or ``L_over_R``.
    L_over_R : float, optional
        ``L / a``, in ``[0, 2)``.
    mass_kg, density_kgpm3 : float, optional
        Exactly one of them; the density is uniform over the union.

    Notes
    -----
    The centres are at ``+-(L/2) e3`` in the body frame (part 0 at ``+L/2``); the
    inertia tensor is ``diag(I_perp, I_perp, I_par)`` (exact, module docstring).

    References
    ----------
    Seed paper Sec. 2.3.2.
    """

    def __init__(self, radius_m, *, L_m=None, L_over_R=None, mass_kg=None, density_kgpm3=None):
        a = _positive("radius_m", radius_m)
        if (L_m is None) == (L_over_R is None):
            raise ParameterError("Dumbbell: give exactly one of L_m or L_over_R")
        if L_m is None:
            try:
                q = float(L_over_R)
            except (TypeError, ValueError):
                raise ParameterError(f"L_over_R: must be a number, got {L_over_R!r}") from None
            if not (math.isfinite(q) and 0.0 <= q < 2.0):
                raise ParameterError(f"L_over_R: must be in [0, 2), got {q!r}")
            L_m = q * a
        volume, I_par, I_perp = dumbbell_geometry(a, L_m)
        self.radius_m = a
        self.L_m = float(L_m)
        self.volume_m3 = volume
        self.mass_kg = _mass_from(volume, mass_kg, density_kgpm3)
        rho = self.mass_kg / volume
        self.inertia_body_kgm2 = np.diag([rho * I_perp, rho * I_perp, rho * I_par])
        self.centres_body_m = np.array([[0.0, 0.0, 0.5 * self.L_m], [0.0, 0.0, -0.5 * self.L_m]])

    @property
    def L_over_R(self):
        """Eccentricity ``L / a``."""
        return self.L_m / self.radius_m

    def __repr__(self):
        return (
            f"Dumbbell(radius_m={self.radius_m:g}, L_over_R={self.L_over_R:g}, "
            f"mass_kg={self.mass_kg:g})"
        )
