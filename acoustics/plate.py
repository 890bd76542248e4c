"""Plate physics for synthesis: bending modes, flexural wave speed, Hertz force pulse.

What a piezo sensor under the plate records (seed paper Sec. 2.1) is modelled as the
response of the plate's bending modes to the Hertz contact force of each impact.

Derivations (the seed paper gives none of this; standard results re-derived here)
----------------------------------------------------------------------------------
*Plate.* A thin (Kirchhoff) plate of thickness h, Young's modulus E, Poisson ratio
nu, density rho has bending stiffness D = E h^3 / (12 (1 - nu^2)). Simply supported on
a rectangle a x b its modes are phi_mn(x, y) = sin(m pi x / a) sin(n pi y / b) with

    f_mn = (pi / 2) sqrt(D / (rho h)) ((m / a)^2 + (n / b)^2),

and modal mass M_mod = rho h a b / 4 (the integral of rho h phi_mn^2). A loss factor
eta gives the amplitude e-folding time T = 2 / (eta omega). The flexural (bending)
wave number is k^4 = omega^2 rho h / D, so the phase speed is

    c(f) = omega / k = sqrt(2 pi f) (D / (rho h))^(1/4)

(dispersive; the group speed is 2 c). The travel delay from impact to sensor uses one
speed, c at a reference frequency (or a given speed).

*Sensor.* A piezo disc bonded to the lower surface gives a charge proportional to the
bending strain there; a disc small against the wavelength measures the areal strain
e = eps_xx + eps_yy = -(h/2) lap(w) (w the deflection, positive in the direction the
ball pushes). For a mode, lap(phi_mn) = -k_mn^2 phi_mn with k_mn^2 = (m pi/a)^2 +
(n pi/b)^2 = omega_mn sqrt(rho h / D), so e_k = (h/2) k_k^2 phi_k(xs) q_k: the strain
signal has the phase of the displacement and an amplitude proportional to omega times
it (the velocity's). The rendered signal is e at the sensor times a gain (full scale
per unit strain).

*Mode response.* The modal coordinate obeys q'' + (2/T) q' + omega0^2 q =
F(t) phi(x0) / M_mod. With the damped angular frequency omega (what is heard),
lambda = -1/T + i omega, the displacement response to a unit impulse is
Im[exp(lambda t)] / omega. The sensor strain from mode k for an impulse P is

    e_k(t) = Im[b_k exp(lambda_k t)] * P,
    b_k = (h/2) k_k^2 phi_k(x0) phi_k(xs) / (M_mod omega_k)     (1/(N s), real),

(explicit modes: b_k = ``mode_amplitudes``, default (h/2) sqrt(rho h/D) / M_mod, a mode
with phi phi = 1), and the response to a force pulse F(s), 0 <= s <= t_c, is
Im[b_k exp(lambda_k t) G_k(t)] with G_k(t) = int_0^min(t, t_c) F(s) exp(-lambda_k s) ds:
exact at any continuous time. Each mode starts smoothly (as t^(7/2) during the contact,
then as sin(omega t)): no step at the onset.

*Hertz pulse.* A sphere (mass m, radius R) hitting a flat plate at normal speed v has
the Hertz contact duration t_c = 2.94 delta_max / v with delta_max =
(15 m v^2 / (16 E* sqrt(R)))^(2/5), i.e.

    t_c = 2.868 (m^2 / (R E*^2 v))^(1/5),   1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2

(Johnson 1985, Sec. 11.4). The force history is close to F = F_max sin(pi t / t_c)^(3/2)
(the indentation is nearly a half sine and F ~ delta^(3/2)); its amplitude is set by
the impulse: int F dt = P = m (V + V') = m V (1 + eps), so
F_max = pi P / (t_c I), I = int_0^pi sin^(3/2) u du = sqrt(pi) Gamma(5/4) / Gamma(7/4)
= 1.74804. The small change of t_c by the inelasticity is neglected.

*Scaling with impact speed.* The mode amplitude is abs(b_k) P abs(S(lambda_k t_c)) with the
normalised pulse spectrum S(z) = int_0^1 s(x) exp(-z x) dx / int_0^1 s(x) dx,
s = sin(pi x)^(3/2). For omega t_c << 1, S -> 1 and the amplitude is proportional to
P = M V (1 + eps): exponent 1 in V (energy exponent 2) at constant eps, up to
O((omega t_c)^2) and O(t_c / T) (the decay during the contact lowers it by ~t_c/(10 T)).
Since t_c ~ V^(-1/5), higher modes gain: d ln|A_k| / d ln V = 1 - (1/5) d ln|S| /
d ln t_c > 1 (1.26 at 40 kHz for the steel ball of Sec. 2.1).

References
----------
Seed paper Sec. 2.1 (steel ball R = 3 mm, M = 0.9 g, piezo under the plate).
K. L. Johnson, *Contact Mechanics* (1985), Sec. 11.4 (Hertz impact).
L. Cremer, M. Heckl, *Structure-Borne Sound* (2005), Ch. 3 (bending waves, plate modes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import erfinv

from model.errors import ParameterError

__all__ = [
    "STEEL",
    "PlateModes",
    "bending_stiffness",
    "flexural_wave_speed",
    "kirchhoff_modes",
    "explicit_modes",
    "effective_modulus",
    "hertz_contact_time",
    "pulse_peak_force",
    "pulse_force",
    "pulse_integral",
    "HERTZ_TC_CONSTANT",
    "SIN32_INTEGRAL",
]

STEEL = {"youngs_modulus_Pa": 200e9, "poisson_ratio": 0.29, "density_kgpm3": 7850.0}

HERTZ_TC_CONSTANT = 2.9432 * (15.0 / 16.0) ** 0.4  # = 2.868: t_c = C (m^2/(R E*^2 v))^(1/5)
SIN32_INTEGRAL = math.sqrt(math.pi) * math.gamma(1.25) / math.gamma(1.75)  # int_0^pi sin^1.5

_N_QUAD = 24  # Gauss-Legendre nodes in the smoothing variable theta (spectral accuracy)


@dataclass(frozen=True)
class PlateModes:
    """A set of plate bending modes.

    Attributes
    ----------
    freq_Hz : ndarray, shape (K,)
        Damped modal frequencies in Hz.
    decay_s : ndarray, shape (K,)
        Amplitude e-folding times in s.
    m, n : ndarray of int, shape (K,), or None
        Mode indices of Kirchhoff modes (None for explicit modes).
    amplitude : ndarray, shape (K,), or None
        Explicit modes: sensor strain per unit impulse (1/(N s)), independent of the
        impact location.
    length_x_m, length_y_m, modal_mass_kg : float
        Plate sides and modal mass rho h a b / 4.
    thickness_m : float
        Plate thickness h (the strain at the surface is h/2 times the curvature).
    n_dropped : int
        Modes discarded (above the frequency limit or beyond max_modes).
    """

    freq_Hz: np.ndarray
    decay_s: np.ndarray
    m: np.ndarray | None
    n: np.ndarray | None
    amplitude: np.ndarray | None
    length_x_m: float
    length_y_m: float
    modal_mass_kg: float
    thickness_m: float
    n_dropped: int = 0

    @property
    def lam(self) -> np.ndarray:
        """Complex rates lambda_k = -1/T_k + i omega_k, shape (K,), in 1/s."""
        return -1.0 / self.decay_s + 2j * np.pi * self.freq_Hz

    def response_per_impulse(
        self, x_m, y_m, *, sensor_x_m: float, sensor_y_m: float, coherent: bool = False
    ):
        """Coefficients b_k (1/(N s)) of impacts at (x_m, y_m), shape (n, K), real.

        The sensor strain from mode k after a unit impulse at time 0 is
        Im[b_k exp(lambda_k t)] (module docstring, *Mode response*). ``coherent``:
        return abs(b_k) (every mode starts in phase; the ``coherent`` wave field of
        :mod:`acoustics.synth`), else the signed modal coefficients.
        """
        x = np.atleast_1d(np.asarray(x_m, dtype=float))[:, None]
        y = np.atleast_1d(np.asarray(y_m, dtype=float))[:, None]
        if self.amplitude is not None:
            b = np.broadcast_to(self.amplitude[None, :], (x.shape[0], self.freq_Hz.size)).copy()
            return np.abs(b) if coherent else b
        kx = np.pi * self.m / self.length_x_m
        ky = np.pi * self.n / self.length_y_m
        phi_s = np.sin(kx * sensor_x_m) * np.sin(ky * sensor_y_m)
        scale = (
            0.5
            * self.thickness_m
            * (kx**2 + ky**2)
            / (self.modal_mass_kg * 2.0 * np.pi * self.freq_Hz)
        )
        b = np.sin(kx * x) * np.sin(ky * y) * (phi_s * scale)[None, :]
        return np.abs(b) if coherent else b


def bending_stiffness(*, thickness_m, youngs_modulus_Pa, poisson_ratio):
    """Plate bending stiffness D = E h^3 / (12 (1 - nu^2)) in N m."""
    return youngs_modulus_Pa * thickness_m**3 / (12.0 * (1.0 - poisson_ratio**2))


def flexural_wave_speed(
    frequency_Hz, *, thickness_m, youngs_modulus_Pa, density_kgpm3, poisson_ratio
):
    """Flexural phase speed c = sqrt(2 pi f) (D / (rho h))^(1/4) in m/s (module docstring)."""
    D = bending_stiffness(
        thickness_m=thickness_m, youngs_modulus_Pa=youngs_modulus_Pa, poisson_ratio=poisson_ratio
    )
    return (
        np.sqrt(2.0 * np.pi * np.asarray(frequency_Hz, dtype=float))
        * (D / (density_kgpm3 * thickness_m)) ** 0.25
    )


def _mode_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A fixed standard-normal number for each mode index pair (m, n).

    From an integer hash of (m, n), so that the detuning of a mode does not depend on
    which other modes are kept (sample rate, ``max_modes``) nor on the run's seed: the
    plate is one fixed imperfect plate.
    """
    h = (m.astype(np.uint64) * np.uint64(73856093)) ^ (n.astype(np.uint64) * np.uint64(19349663))
    h = (h ^ (h >> np.uint64(13))) * np.uint64(0x5BD1E995) & np.uint64(0xFFFFFFFF)
    h = h ^ (h >> np.uint64(15))
    u = (h.astype(np.float64) + 0.5) / 2.0**32
    return math.sqrt(2.0) * erfinv(2.0 * u - 1.0)


def kirchhoff_modes(
    *,
    length_x_m,
    length_y_m,
    thickness_m,
    youngs_modulus_Pa,
    density_kgpm3,
    poisson_ratio,
    loss_factor,
    f_max_Hz,
    max_modes,
    frequency_jitter: float = 0.0,
) -> PlateModes:
    """Modes of a simply supported rectangular Kirchhoff plate below ``f_max_Hz``.

    Returns the lowest ``max_modes`` modes f_mn = (pi/2) sqrt(D/(rho h)) ((m/a)^2 + (n/b)^2)
    with decay times T = 2 / (eta omega) (module docstring).

    ``frequency_jitter`` detunes each mode by the relative amount ``jitter * z_mn`` with a
    fixed standard-normal ``z_mn`` per index pair (:func:`_mode_normals`). The ideal plate's
    frequencies are commensurate (integer combinations of one constant), so modes that
    start in phase come back into phase at fractions of a^2/C: an ideal plate "refocuses"
    an impact several times, which a real plate (thickness variations, clamping, the
    sensor's mass) does not. A detuning of ~1 % removes that artefact.

    References
    ----------
    Cremer & Heckl, *Structure-Borne Sound*, Ch. 3.
    """
    D = bending_stiffness(
        thickness_m=thickness_m, youngs_modulus_Pa=youngs_modulus_Pa, poisson_ratio=poisson_ratio
    )
    scale = 0.5 * np.pi * math.sqrt(D / (density_kgpm3 * thickness_m))
    m_max = int(length_x_m * math.sqrt(f_max_Hz / scale)) + 1
    n_max = int(length_y_m * math.sqrt(f_max_Hz / scale)) + 1
    if m_max * n_max > 4_000_000:
        raise ParameterError(
            f"plate has ~{m_max * n_max} modes below {f_max_Hz:g} Hz: too many; use a smaller "
            "or thicker plate, or give [plate] frequencies_Hz explicitly"
        )
    mm, nn = np.meshgrid(np.arange(1, m_max + 1), np.arange(1, n_max + 1), indexing="ij")
    f = scale * ((mm / length_x_m) ** 2 + (nn / length_y_m) ** 2)
    keep = f.ravel() < f_max_Hz
    f, mm, nn = f.ravel()[keep], mm.ravel()[keep], nn.ravel()[keep]
    if frequency_jitter:
        f = f * np.maximum(1.0 + frequency_jitter * _mode_normals(mm, nn), 0.5)
    order = np.lexsort((nn, mm, f))  # deterministic order, ties broken by (m, n)
    n_below = order.size
    order = order[:max_modes]
    f = f[order]
    decay = 2.0 / (loss_factor * 2.0 * np.pi * f)
    return PlateModes(
        freq_Hz=f,
        decay_s=decay,
        m=mm[order],
        n=nn[order],
        amplitude=None,
        length_x_m=length_x_m,
        length_y_m=length_y_m,
        modal_mass_kg=density_kgpm3 * thickness_m * length_x_m * length_y_m / 4.0,
        thickness_m=thickness_m,
        n_dropped=n_below - order.size,
    )


def explicit_modes(
    freq_Hz,
    *,
    decay_s,
    amplitude,
    f_max_Hz,
    max_modes,
    length_x_m,
    length_y_m,
    modal_mass_kg,
    thickness_m,
    default_amplitude,
) -> PlateModes:
    """Modes given explicitly; those at or above ``f_max_Hz`` (and beyond ``max_modes``) dropped.

    ``amplitude`` (strain per unit impulse, 1/(N s)) defaults to ``default_amplitude``
    for every mode ((h/2) sqrt(rho h / D) / M_mod: a plate mode with phi phi = 1).
    """
    freq = np.asarray(freq_Hz, dtype=float)
    decay = np.broadcast_to(np.asarray(decay_s, dtype=float), freq.shape)
    amp = (
        np.full(freq.shape, default_amplitude)
        if amplitude is None
        else np.broadcast_to(np.asarray(amplitude, dtype=float), freq.shape)
    )
    keep = np.flatnonzero(freq < f_max_Hz)[:max_modes]
    return PlateModes(
        freq_Hz=freq[keep].copy(),
        decay_s=decay[keep].copy(),
        m=None,
        n=None,
        amplitude=amp[keep].copy(),
        length_x_m=length_x_m,
        length_y_m=length_y_m,
        modal_mass_kg=modal_mass_kg,
        thickness_m=thickness_m,
        n_dropped=freq.size - keep.size,
    )


def effective_modulus(E1_Pa, nu1, E2_Pa=None, nu2=0.0):
    """Hertz contact modulus E* with 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 (E2 None: rigid)."""
    inv = (1.0 - nu1**2) / E1_Pa
    if E2_Pa is not None:
        inv = inv + (1.0 - nu2**2) / E2_Pa
    return 1.0 / inv


def hertz_contact_time(v_mps, *, mass_kg, radius_m, E_eff_Pa):
    """Hertz contact duration t_c = 2.868 (m^2 / (R E*^2 v))^(1/5) in s, vectorised.

    References
    ----------
    Johnson, *Contact Mechanics* (1985), Eq. (11.24)-(11.25).
    """
    v = np.asarray(v_mps, dtype=float)
    return HERTZ_TC_CONSTANT * (mass_kg**2 / (radius_m * E_eff_Pa**2 * v)) ** 0.2


def pulse_peak_force(impulse_Ns, contact_time_s):
    """F_max = pi P / (t_c I) of the sin^(3/2) pulse of impulse P (N)."""
    return np.pi * np.asarray(impulse_Ns) / (np.asarray(contact_time_s) * SIN32_INTEGRAL)


def pulse_force(t_s, *, impulse_Ns, contact_time_s):
    """The force F(t) = F_max sin(pi t / t_c)^(3/2) on 0 <= t <= t_c, zero elsewhere (N)."""
    t = np.asarray(t_s, dtype=float)
    inside = (t >= 0) & (t <= contact_time_s)
    s = np.sin(np.pi * np.clip(t / contact_time_s, 0.0, 1.0))
    return np.where(inside, pulse_peak_force(impulse_Ns, contact_time_s) * s**1.5, 0.0)


def _quadrature():
    """Nodes theta in (0, 1), weights, and x(theta) = (1 - cos(pi theta)) / 2 (for x_u = 1).

    Substituting x = x_u (1 - cos(pi theta)) / 2 makes sin(pi x)^(3/2) a smooth function
    of theta at both ends, so Gauss-Legendre converges spectrally.
    """
    g, w = np.polynomial.legendre.leggauss(_N_QUAD)
    theta = 0.5 * (g + 1.0)
    return theta, 0.5 * w


_THETA, _WTHETA = _quadrature()
_S_NORM = float(
    np.sum(
        _WTHETA
        * 0.5
        * np.pi
        * np.sin(np.pi * _THETA)
        * np.sin(np.pi * 0.5 * (1.0 - np.cos(np.pi * _THETA))) ** 1.5
    )
)


def pulse_integral(lam, *, impulse_Ns, contact_time_s, upto_s=None):
    """G = int_0^u F(s) exp(-lam s) ds of the Hertz pulse, u = min(upto_s, t_c).

    Parameters
    ----------
    lam : complex ndarray, shape (K,)
        Mode rates lambda_k (1/s).
    impulse_Ns, contact_time_s : float or ndarray, shape (n,)
        Impulse P and contact duration t_c of each of n impacts.
    upto_s : float or ndarray, shape (n,), optional
        Upper limit (default t_c: the whole pulse).

    Returns
    -------
    complex ndarray, shape (n, K)
        G(u); G = P exactly when lam = 0 and u >= t_c (the quadrature is normalised).
    """
    P = np.atleast_1d(np.asarray(impulse_Ns, dtype=float))
    tc = np.atleast_1d(np.asarray(contact_time_s, dtype=float))
    xu = (
        np.ones_like(tc)
        if upto_s is None
        else np.clip(np.atleast_1d(np.asarray(upto_s, dtype=float)) / tc, 0.0, 1.0)
    )
    # x = xu (1 - cos(pi theta)) / 2,  dx = xu (pi/2) sin(pi theta) dtheta
    x = xu[:, None] * 0.5 * (1.0 - np.cos(np.pi * _THETA))[None, :]  # (n, Q)
    wx = xu[:, None] * (_WTHETA * 0.5 * np.pi * np.sin(np.pi * _THETA))[None, :]
    f = wx * np.sin(np.pi * x) ** 1.5 / _S_NORM  # (n, Q)
    ph = np.exp(-(tc[:, None, None] * x[:, :, None]) * np.asarray(lam)[None, None, :])
    return P[:, None] * np.einsum("nq,nqk->nk", f, ph)
