"""Rough spheres: a central sphere covered by spherical asperities (seed paper Sec. 2.2, 3.1).

Geometry (decided and derived here)
-----------------------------------
A central sphere of radius ``R`` carries ``N`` asperities, spheres of radius ``rho_k``
whose centres sit *on* its surface at ``R u_k`` (``u_k`` unit vectors, body frame,
uniformly random). For a unit direction ``d`` (body frame; the downward world
direction ``d = rot^T (-e_z)``) the extreme point of asperity k along ``d`` is
``R u_k + rho_k d``, at distance (support value)

    s_k(d) = R (u_k . d) + rho_k

from the centre along ``d``. The body's support value along ``d`` is
``S(d) = max(R, max_k s_k(d))`` — the central sphere itself (support ``R``) can touch
when the asperities are sparse. The contact point, relative to the centre and in
the world frame, is ``r = R rot u_k - rho_k e_z`` for the winning asperity, or
``r = -R e_z`` for the bare sphere (index -1). Ties are broken towards the lowest
index (bare sphere = -1 first), exactly as ``numpy.argmax`` would. For equal radii
the winner is the asperity nearest the south pole, as in the paper.

An asperity can win only if ``s_k >= R``, i.e. ``1 - u_k.d <= rho_k/R``: its polar
angle obeys ``sin(theta_k) <= sqrt(2 rho_max / R)``. This bounds the search and the
rate of change of ``S`` under rotation (used by the bouncing engine):
``|dS/dt| <= |Omega| sqrt(2 R rho_max)``.

Spatial index (exact, identical to brute force)
-----------------------------------------------
Asperities are split into radius classes (one class for equal radii; equal-width
classes in ``rho`` otherwise) and, within a class, binned into a cubic 3-D grid of
cell size ``h`` over the unit vectors ``u_k`` (the occupied cells form a shell; the
sorted list of occupied cell keys is searched by bisection, O(log N)). Points are
stored sorted by (class, cell), so the asperity index is the position in that order.
The query visits the cells of a class in Chebyshev rings ``m = 0, 1, 2, ...`` around
the cell of ``d``. A point in a cell at ring distance ``>= m + 1`` differs from ``d`` by
at least ``m h`` in one coordinate, so ``|u - d| >= m h`` and ::

    s <= R (1 - (m h)^2 / 2) + rho_hi(class)        (u.d = 1 - |u - d|^2 / 2).

The ring loop stops as soon as the best value found beats this bound; a cell whose
box is farther than the bound allows is skipped without lookup; a class whose
``R + rho_hi`` cannot beat the best is skipped. This is exact (a rounding margin of
``1e-12 R`` is added to every bound); tests compare with brute force.

Statistical rough sphere (Eqs. (11)–(15))
-----------------------------------------
No asperity list: the distance of the contact asperity from the axis is Rayleigh,
``P(r_xy <= t) = 1 - exp(-lambda pi t^2)``, ``lambda = N / (4 pi R^2)``; the azimuth is
uniform; ``r_z = -sqrt(R^2 - r_xy^2) - rho`` (Eq. (12)). By inversion,
``r_xy = sqrt(-ln(1 - u1) / (lambda pi))``, ``theta = 2 pi u2``. The flat-disc
approximation of Eq. (14) allows ``r_xy > R`` with probability ``exp(-N/4)``; such a
draw is clamped to ``r_xy = R``.

References
----------
Seed paper Sec. 2.2, 2.3.1, Eqs. (11)–(15); M. Montaine et al., PRE 84, 041306 (2011).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from model.cor import _positive as _positive_float
from model.errors import ParameterError

POINTS_PER_CELL = 3.0  # target mean occupancy of a grid cell (fewer: more empty lookups)
N_RADIUS_CLASSES = 16  # classes of a radius distribution: search slack rho_max/16 per class
_BOUND_MARGIN = 1e-12  # relative rounding margin (times R) on every search bound


# ----------------------------------------------------------------------------- index build
def _build_index(U, rho, n_classes):
    """Sort asperities by (radius class, grid cell) and build the per-class cell tables."""
    N = U.shape[0]
    rho_max = float(rho.max()) if N else 0.0
    if N == 0:
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return (
            z,
            z,
            z,
            z,
            np.zeros(0),
            np.zeros(0, dtype=np.int64),
            np.zeros(0),
            np.zeros(1, dtype=np.int64),
            zi,
            np.zeros(1, dtype=np.int64),
            rho_max,
        )
    if n_classes == 1 or rho_max == rho.min():
        cls = np.zeros(N, dtype=np.int64)
        n_classes = 1
    else:
        # class 0 holds the largest radii: classes are searched in this order
        cls = np.minimum(((rho_max - rho) / rho_max * n_classes).astype(np.int64), n_classes - 1)
    counts = np.bincount(cls, minlength=n_classes)
    h = np.sqrt(1.5 * 4 * np.pi * POINTS_PER_CELL / np.maximum(counts, 1))
    h = np.minimum(h, 0.5)
    G = np.floor(2.0 / h).astype(np.int64) + 2
    ijk = np.floor((U + 1.0) / h[cls][:, None]).astype(np.int64)
    key = (ijk[:, 0] * G[cls] + ijk[:, 1]) * G[cls] + ijk[:, 2]
    order = np.lexsort((key, cls))
    U = U[order]
    rho = rho[order]
    key = key[order]
    cls = cls[order]
    # occupied cells, in (class, key) order
    new = np.ones(N, dtype=bool)
    new[1:] = (key[1:] != key[:-1]) | (cls[1:] != cls[:-1])
    first = np.flatnonzero(new)
    keys = key[first]
    kstart = np.append(first, N).astype(np.int64)
    cell_cls = cls[first]
    cls_kstart = np.searchsorted(cell_cls, np.arange(n_classes + 1)).astype(np.int64)
    rho_hi = np.array([rho[cls == c].max() if counts[c] else 0.0 for c in range(n_classes)])
    ux = np.ascontiguousarray(U[:, 0])
    uy = np.ascontiguousarray(U[:, 1])
    uz = np.ascontiguousarray(U[:, 2])
    return (ux, uy, uz, rho, h.astype(np.float64), G, rho_hi, cls_kstart, keys, kstart, rho_max)


@njit(cache=True)
def _find_key(keys, lo, hi, key):
    """Index of ``key`` in the sorted ``keys[lo:hi]``, or -1 (bisection)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    if lo < keys.size and keys[lo] == key:
        return lo
    return -1


@njit(cache=True)
def _axis_gap(x, lo, h):
    """Distance of x from the interval [lo, lo + h] (0 inside)."""
    if x < lo:
        return lo - x
    if x > lo + h:
        return x - lo - h
    return 0.0


@njit(cache=True)
def _support_query(
    dx,
    dy,
    dz,
    exclude,
    floor,
    floor_idx,
    R,
    ux,
    uy,
    uz,
    rho,
    cls_h,
    cls_G,
    cls_rho_hi,
    cls_kstart,
    keys,
    kstart,
):
    """argmax of the support along the unit body-frame direction d over the asperities
    (except ``exclude``) and a floor candidate (``floor``, ``floor_idx``).

    The floor is the bare sphere (``R, -1``) in a contact query; the engine passes a
    lower floor with index -2 when the sphere itself is excluded. Returns
    (index, support value). Exact: same result as :func:`_support_bruteforce`.
    """
    best = floor
    best_i = floor_idx
    margin = _BOUND_MARGIN * R
    for c in range(cls_h.size):
        rho_hi = cls_rho_hi[c]
        if R + rho_hi + margin < best:
            continue
        h = cls_h[c]
        G = cls_G[c]
        k0 = cls_kstart[c]
        k1 = cls_kstart[c + 1]
        if k0 == k1:
            continue
        ix = int(math.floor((dx + 1.0) / h))
        iy = int(math.floor((dy + 1.0) / h))
        iz = int(math.floor((dz + 1.0) / h))
        m = 0
        while True:
            if m >= 1:
                reach = (m - 1) * h
                if R * (1.0 - 0.5 * reach * reach) + rho_hi + margin < best:
                    break
                if m > G:
                    break
            for a in range(-m, m + 1):
                i = ix + a
                if i < 0 or i >= G:
                    continue
                for b in range(-m, m + 1):
                    j = iy + b
                    if j < 0 or j >= G:
                        continue
                    face = a == -m or a == m or b == -m or b == m
                    cstep = 1 if face else 2 * m
                    if m == 0:
                        cstep = 1
                    for cc in range(-m, m + 1, cstep):
                        k = iz + cc
                        if k < 0 or k >= G:
                            continue
                        # distance from d to the cell box: skip a cell that cannot win
                        ex = _axis_gap(dx, i * h - 1.0, h)
                        ey = _axis_gap(dy, j * h - 1.0, h)
                        ez = _axis_gap(dz, k * h - 1.0, h)
                        dist2 = ex * ex + ey * ey + ez * ez
                        if R * (1.0 - 0.5 * dist2) + rho_hi + margin < best:
                            continue
                        pos = _find_key(keys, k0, k1, (i * G + j) * G + k)
                        if pos < 0:
                            continue
                        for p in range(kstart[pos], kstart[pos + 1]):
                            s = R * (ux[p] * dx + uy[p] * dy + uz[p] * dz) + rho[p]
                            if s > best or (s == best and p < best_i):
                                if p != exclude:
                                    best = s
                                    best_i = p
            m += 1
    return best_i, best


@njit(cache=True)
def _support_bruteforce(dx, dy, dz, exclude, floor, floor_idx, R, ux, uy, uz, rho):
    """Slow reference of :func:`_support_query`: scan every asperity."""
    best = floor
    best_i = floor_idx
    for p in range(ux.size):
        s = R * (ux[p] * dx + uy[p] * dy + uz[p] * dz) + rho[p]
        if (s > best or (s == best and p < best_i)) and p != exclude:
            best = s
            best_i = p
    return best_i, best


@njit(cache=True)
def contact_kernel(
    rot, R, ux, uy, uz, rho, cls_h, cls_G, cls_rho_hi, cls_kstart, keys, kstart, rho_max
):
    """Contact vector (world, from the centre) and asperity index for orientation ``rot``; njit.

    ``rot`` is world-from-body; the index is -1 when the bare central sphere touches.
    Call as ``contact_kernel(rot, *sphere.kernel_arrays)``.
    """
    dx = -rot[2, 0]
    dy = -rot[2, 1]
    dz = -rot[2, 2]
    idx, _ = _support_query(
        dx,
        dy,
        dz,
        -3,
        R,
        -1,
        R,
        ux,
        uy,
        uz,
        rho,
        cls_h,
        cls_G,
        cls_rho_hi,
        cls_kstart,
        keys,
        kstart,
    )
    return _contact_vector(rot, idx, R, ux, uy, uz, rho), idx


@njit(cache=True)
def _contact_vector(rot, idx, R, ux, uy, uz, rho):
    """World contact vector ``R rot u_idx - rho_idx e_z`` (``-R e_z`` for idx < 0)."""
    r = np.empty(3)
    if idx < 0:
        r[0] = 0.0
        r[1] = 0.0
        r[2] = -R
        return r
    for i in range(3):
        r[i] = R * (rot[i, 0] * ux[idx] + rot[i, 1] * uy[idx] + rot[i, 2] * uz[idx])
    r[2] -= rho[idx]
    return r


# ----------------------------------------------------------------------------- validation
def _count(name, x, hi):
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise ParameterError(f"{name}: must be an integer, got {x!r}")
    if not 1 <= x <= hi:
        raise ParameterError(f"{name}: must be in [1, {hi:g}], got {x}")
    return int(x)


def _valid_rot(rot):
    try:
        Q = np.asarray(rot, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError("rot_world_from_body: must be a (3, 3) rotation matrix") from None
    if Q.shape != (3, 3) or not np.all(np.isfinite(Q)):
        raise ParameterError(f"rot_world_from_body: must be a finite (3, 3) matrix, got {Q.shape}")
    if not np.allclose(Q.T @ Q, np.eye(3), atol=1e-9) or np.linalg.det(Q) < 0:
        raise ParameterError("rot_world_from_body: must be a proper rotation (Q^T Q = 1, det = +1)")
    return np.ascontiguousarray(Q)


def _check_geometry(R, rho):
    if rho >= R:
        raise ParameterError(
            f"asperity_radius_m: must be smaller than the sphere radius ({R:g} m), got {rho:g}"
        )


# ----------------------------------------------------------------------------- public classes
class ExplicitRoughSphere:
    """Rough sphere with an explicit list of asperities and an exact spatial index.

    Parameters
    ----------
    radius_m : float
        Radius ``R`` of the central sphere, m.
    n_asperities : int
        Number of asperities (1 … 5e7; 3e6 needs ~130 MB and ~2 s to build).
    asperity_radius_m : float
        Asperity radius ``rho`` (``"fixed"``) or maximum radius ``rho_max``
        (``"uniform"``: radii uniform in (0, rho_max]), m; ``< R``.
    radius_distribution : {"fixed", "uniform"}
    rng : numpy.random.Generator or int
        Source of the asperity positions (and radii).

    Attributes
    ----------
    unit_vectors_body : ndarray, shape (N, 3)
        Asperity directions ``u_k`` (body frame) in index order.
    radii_m : ndarray, shape (N,)
    kernel_arrays : tuple
        Arguments after ``rot`` of :func:`contact_kernel` (and of the engine).

    References
    ----------
    Seed paper Sec. 2.2 and 2.3.1; module docstring for the geometry and the index.
    """

    def __init__(
        self, radius_m, *, n_asperities, asperity_radius_m, radius_distribution="fixed", rng=None
    ):
        self.radius_m = _positive_float("radius_m", radius_m)
        self.n_asperities = _count("n_asperities", n_asperities, 5e7)
        self.asperity_radius_m = _positive_float("asperity_radius_m", asperity_radius_m)
        _check_geometry(self.radius_m, self.asperity_radius_m)
        if radius_distribution not in ("fixed", "uniform"):
            raise ParameterError(
                f"radius_distribution: must be 'fixed' or 'uniform', got {radius_distribution!r}"
            )
        self.radius_distribution = radius_distribution
        if rng is None or isinstance(rng, int | np.integer):
            rng = np.random.default_rng(rng)
        N = self.n_asperities
        U = rng.standard_normal((N, 3))
        U /= np.sqrt(np.einsum("ij,ij->i", U, U))[:, None]
        if radius_distribution == "fixed":
            rho = np.full(N, self.asperity_radius_m)
            n_classes = 1
        else:
            rho = self.asperity_radius_m * (1.0 - rng.random(N))  # uniform in (0, rho_max]
            n_classes = N_RADIUS_CLASSES
        self._set_arrays(_build_index(U, rho, n_classes))

    @classmethod
    def from_asperities(cls, radius_m, unit_vectors, radii_m, *, n_radius_classes=None):
        """Build from given asperity directions (normalised here) and radii (tests, ties).

        The asperities are stored re-ordered by (radius class, grid cell) — a stable sort,
        so identical directions keep their input order — and an asperity index always
        refers to that stored order (``unit_vectors_body``, ``radii_m``).
        """
        self = cls.__new__(cls)
        self.radius_m = _positive_float("radius_m", radius_m)
        U = np.array(unit_vectors, dtype=np.float64, ndmin=2)
        rho = np.broadcast_to(np.asarray(radii_m, dtype=np.float64), (U.shape[0],)).copy()
        if U.shape[1] != 3 or U.shape[0] < 1 or not np.all(np.isfinite(U)):
            raise ParameterError("unit_vectors: must be a finite (N, 3) array, N >= 1")
        nrm = np.sqrt(np.einsum("ij,ij->i", U, U))
        if np.any(nrm == 0):
            raise ParameterError("unit_vectors: zero vector")
        if not (np.all(np.isfinite(rho)) and np.all(rho > 0)):
            raise ParameterError("radii_m: must be finite and > 0")
        U /= nrm[:, None]
        self.n_asperities = U.shape[0]
        self.asperity_radius_m = float(rho.max())
        _check_geometry(self.radius_m, self.asperity_radius_m)
        self.radius_distribution = "fixed" if np.all(rho == rho[0]) else "given"
        ncls = n_radius_classes or (1 if self.radius_distribution == "fixed" else N_RADIUS_CLASSES)
        self._set_arrays(_build_index(U, rho, ncls))
        return self

    def _set_arrays(self, built):
        (ux, uy, uz, rho, h, G, rho_hi, cls_kstart, keys, kstart, rho_max) = built
        self.kernel_arrays = (
            self.radius_m,
            ux,
            uy,
            uz,
            rho,
            h,
            G,
            rho_hi,
            cls_kstart,
            keys,
            kstart,
            rho_max,
        )
        self.rho_max_m = rho_max

    @property
    def unit_vectors_body(self):
        _, ux, uy, uz = self.kernel_arrays[:4]
        return np.column_stack([ux, uy, uz])

    @property
    def radii_m(self):
        return self.kernel_arrays[4]

    @property
    def nbytes(self):
        """Memory held by the asperity arrays and the index, bytes."""
        return sum(a.nbytes for a in self.kernel_arrays if isinstance(a, np.ndarray))

    def contact(self, rot_world_from_body):
        """Contact vector and asperity index for an orientation, through the index.

        Parameters
        ----------
        rot_world_from_body : array_like, shape (3, 3)
            Orientation (a body vector b is ``rot @ b`` in the world frame).

        Returns
        -------
        r_world : ndarray, shape (3,)
            Contact point relative to the centre, world frame (z up; ``r_z < 0``), m.
        index : int
            Asperity index (position in ``unit_vectors_body``), -1 for the bare sphere.
        """
        rot = _valid_rot(rot_world_from_body)
        r, idx = contact_kernel(rot, *self.kernel_arrays)
        return r, int(idx)

    def contact_bruteforce(self, rot_world_from_body):
        """Same as :meth:`contact` by scanning all asperities (slow reference)."""
        rot = _valid_rot(rot_world_from_body)
        R, ux, uy, uz, rho = self.kernel_arrays[:5]
        idx, _ = _support_bruteforce(
            -rot[2, 0], -rot[2, 1], -rot[2, 2], -3, R, -1, R, ux, uy, uz, rho
        )
        return _contact_vector(rot, idx, R, ux, uy, uz, rho), int(idx)

    def support(self, d_body, *, exclude=-3, floor=None, bruteforce=False):
        """Support value ``S(d)`` (m) and its index along a body-frame direction (normalised).

        ``exclude``: an asperity index left out (-3: none). ``floor``: replaces the bare
        sphere (support R, index -1) by a candidate of support ``floor`` and index -2.
        """
        d = np.asarray(d_body, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.any(d):
            raise ParameterError("d_body: must be a finite non-zero 3-vector")
        d = d / np.linalg.norm(d)
        fl, fi = (self.radius_m, -1) if floor is None else (float(floor), -2)
        args = (d[0], d[1], d[2], int(exclude), fl, fi)
        if bruteforce:
            idx, s = _support_bruteforce(*args, *self.kernel_arrays[:5])
        else:
            idx, s = _support_query(*args, *self.kernel_arrays[:-1])
        return float(s), int(idx)


@njit(cache=True)
def statistical_contact_from_uniforms(u1, u2, R, rho, lam):
    """Contact vector of the statistical rough sphere from two uniforms in [0, 1); njit.

    ``r_xy = sqrt(-ln(1 - u1) / (lambda pi))`` (inverse of Eq. (14), clamped to ``R``),
    ``theta = 2 pi u2`` (Sec. 3.1.3), ``r_z = -sqrt(R^2 - r_xy^2) - rho`` (Eq. (12)).

    Returns
    -------
    r : ndarray, shape (3,)
        World frame, z up, m.
    """
    rxy = math.sqrt(-math.log1p(-u1) / (lam * math.pi))
    if rxy > R:
        rxy = R
    th = 2.0 * math.pi * u2
    r = np.empty(3)
    r[0] = rxy * math.cos(th)
    r[1] = rxy * math.sin(th)
    r[2] = -math.sqrt(max(R * R - rxy * rxy, 0.0)) - rho
    return r


@njit(cache=True)
def _statistical_batch(u1, u2, R, rho, lam):
    out = np.empty((u1.size, 3))
    for i in range(u1.size):
        out[i] = statistical_contact_from_uniforms(u1[i], u2[i], R, rho, lam)
    return out


class StatisticalRoughSphere:
    """Rough sphere whose contact point is drawn from Eqs. (11)–(15); no asperity list.

    Parameters
    ----------
    radius_m : float
        Central sphere radius ``R``, m.
    n_asperities : int
        Number of asperities ``N``; sets ``lambda = N / (4 pi R^2)`` (per m^2).
    asperity_radius_m : float
        Asperity radius ``rho``, m (``< R``).

    Notes
    -----
    Only the contact geometry is modelled here; it assumes no contact law. The impulse
    is the engine's (``model.impact``, the scene's ``[ball] contact``: "paper",
    "frictionless" or "rough"), so a simulation with this sphere follows the scene's law.
    The analytic p_eps built on the same geometry (``model.distribution``) is the seed's
    "paper" law, with a closed form for "frictionless" too; "rough" is Monte Carlo only.

    References
    ----------
    Seed paper Eqs. (11)–(15).
    """

    def __init__(self, radius_m, *, n_asperities, asperity_radius_m):
        self.radius_m = _positive_float("radius_m", radius_m)
        self.n_asperities = _count("n_asperities", n_asperities, 1e12)
        self.asperity_radius_m = _positive_float("asperity_radius_m", asperity_radius_m)
        _check_geometry(self.radius_m, self.asperity_radius_m)
        self.lam_per_m2 = self.n_asperities / (4.0 * math.pi * self.radius_m**2)
        self.rho_max_m = self.asperity_radius_m

    def sample_contact(self, rng, size=None):
        """Draw contact vectors (world frame, z up, ``r_z < 0``), shape (3,) or (size, 3)."""
        n = 1 if size is None else int(size)
        u = rng.random((2, n))
        r = _statistical_batch(u[0], u[1], self.radius_m, self.asperity_radius_m, self.lam_per_m2)
        return r[0] if size is None else r
