"""Run the homogeneous-cooling DSMC (:mod:`dsmc.kernel`) and fit its cooling law.

:func:`run_cooling` validates, prepares the initial Maxwellian and calls the numba kernel
chunk by chunk over a logarithmic grid of output times until ``T`` has fallen to the
requested value. :func:`fit_cooling` fits ``T = T0/(1 + tau/tau0)^k`` to a window of the
run. Units as in :mod:`dsmc.theory` (defaults ``m = 1``, ``n sigma^2 = 1``, ``T0 = 1``).

References
----------
Seed paper Sec. 4.3, Eqs. (52), (55), (56).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from dsmc import blocked, theory
from dsmc import kernel as kernel_mod
from model import calibration as cal
from model.errors import FitError, ParameterError

GMAX_FACTOR = 7.0  # g_max = 7 v_T, seed paper Eq. (55)
POINTS_PER_DECADE = 20  # output times per decade of tau: 20 resolve the log-log slope
# Decades of T a run may ask for; beyond ~300 T underflows double precision. Reachable
# because the kernels remove the rounding drift of the mean velocity (kernel.remove_mean).
MAX_DECADES = 100
# particles per kernel: float64 (N, 3) = 24 B each, 1.2 GB at 5e7; the blocked kernel's
# float32 state and its reshuffle buffer are 24 B each too, 4.8 GB at 2e8
MAX_PARTICLES = {"serial": 50_000_000, "blocked": 200_000_000}
MAX_COLLISIONS_PER_PARTICLE = 1e5  # safety stop: a gas that does not cool never ends


@dataclass
class CoolingRun:
    """The outcome of :func:`run_cooling` (arrays of shape (n,), n output times incl. tau = 0)."""

    tau: np.ndarray
    T: np.ndarray
    collisions_per_particle: np.ndarray
    n_particles: int
    T0: float
    m: float
    n_sigma2: float
    candidates: int
    accepted: int
    bound_violations: int
    max_gn_over_vT: float
    gmax_factor_final: float
    run_time_s: float
    reached_target: bool
    cpu_time_s: float = math.nan
    cor_label: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def accepted_per_s(self):
        return self.accepted / self.run_time_s if self.run_time_s > 0 else math.nan

    @property
    def accepted_per_cpu_s(self):
        return self.accepted / self.cpu_time_s if self.cpu_time_s > 0 else math.nan

    @property
    def candidates_per_s(self):
        return self.candidates / self.run_time_s if self.run_time_s > 0 else math.nan

    @property
    def violation_fraction(self):
        return self.bound_violations / self.candidates if self.candidates else 0.0


def _positive(name, x, *, integer=False):
    try:
        y = int(x) if integer else float(x)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name}: must be a number, got {x!r}") from None
    if integer and y != x:
        raise ParameterError(f"{name}: must be an integer, got {x!r}")
    if not (math.isfinite(y) and y > 0):
        raise ParameterError(f"{name}: must be finite and > 0, got {x!r}")
    return y


def maxwellian(n_particles, *, T0=1.0, m=1.0, rng):
    """Velocities (N, 3) of a Maxwellian at exactly ``T0`` with zero total momentum.

    Gaussian components of variance ``T0/m``; the mean velocity is subtracted and the
    velocities are scaled so that ``m <v^2>/3 = T0`` exactly (no sampling noise in T0).
    """
    v = rng.standard_normal((n_particles, 3)) * math.sqrt(T0 / m)
    v -= v.mean(axis=0)
    v *= math.sqrt(3.0 * T0 / m / np.mean(np.sum(v * v, axis=1)))
    return v


def visited_speeds(T0, T_stop, m):
    """``(g_min, g_max)``: the normal relative speeds a run from ``T0`` to ``T_stop`` visits.

    ``15 v_T(T0)`` above (a larger ``|g_n|`` has probability < 1e-50) and ``1e-6 v_T`` at
    the final temperature below (slower collisions carry a negligible share of the energy
    loss), ``v_T = sqrt(2 T / m)``.
    """
    return 1e-6 * math.sqrt(2.0 * T_stop / m), 15.0 * math.sqrt(2.0 * T0 / m)


def collisions_needed(cor, *, T0=1.0, T_stop, m=1.0):
    """Collisions per particle to cool from ``T0`` to ``T_stop`` (Maxwellian estimate).

    A collision of normal relative speed ``g_n`` removes ``(m/4)(1 - eps^2) g_n^2``; over
    a Maxwellian (``s^2 = 2T/m``) collisions are weighted by ``|g_n|``, so ``g_n^2`` has
    mean ``2 s^2`` and the energy loss per collision is ``H(T) T`` with
    ``H = <(1 - eps^2) g^3>_M / <g^3>_M``. With ``E = (3/2) N T`` and ``c = 2 C/N`` this
    gives ``dc = -3 dlnT / H(T)`` (for constant eps: ``c = 3 ln(T0/T) / (1 - eps^2)``).

    Returns ``inf`` if the gas does not cool (``H <= 0``) somewhere on the way.

    Examples
    --------
    >>> from dsmc import laws
    >>> round(collisions_needed(laws.constant(0.9), T_stop=1e-4), 1)
    145.4
    """
    lnT = np.linspace(math.log(T_stop), math.log(T0), max(int(20 * math.log10(T0 / T_stop)), 2) + 1)
    x = np.linspace(0.0, 8.0, 161)[1:]  # g/s; the weight x^3 exp(-x^2/2) is 1e-12 at 8
    w = x**3 * np.exp(-0.5 * x * x)
    if cor.kind == "constant":
        H = np.full(lnT.shape, 1.0 - cor.eps**2)
    else:
        s = np.sqrt(2.0 * np.exp(lnT) / m)
        h = cor.mean_one_minus_eps2((s[:, None] * x[None, :]).ravel()).reshape(s.size, x.size)
        H = (h * w).sum(axis=1) / w.sum()
    if not np.all(H > 0):
        return math.inf
    f = 3.0 / H
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(lnT)))


def check_speed_range(cor, T0, T_stop, m):
    """Refuse a calibration that is not physical at the speeds the run will visit
    (:func:`model.calibration.check_physical`)."""
    if cor.kind != "stochastic":
        return
    vmin, vmax = visited_speeds(T0, T_stop, m)
    cal.check_physical(
        cor.calibration,
        np.geomspace(vmin, vmax, 400),
        where=f"the speeds this run visits, [{vmin:.3g}, {vmax:.3g}]",
    )


def run_cooling(
    cor,
    *,
    n_particles=100_000,
    T0=1.0,
    m=1.0,
    n_sigma2=1.0,
    decades=None,
    until=None,
    tau_max=None,
    rng,
    gmax_factor=GMAX_FACTOR,
    points_per_decade=POINTS_PER_DECADE,
    rescale=True,
    velocities=None,
    max_collisions_per_particle=MAX_COLLISIONS_PER_PARTICLE,
    progress=None,
    kernel="serial",
    threads=None,
    block_size=None,
    reshuffle_every=None,
):
    """DSMC of the homogeneous cooling state with COR law ``cor``.

    Parameters
    ----------
    cor : dsmc.laws.CorModel
        Constant, viscoelastic or stochastic COR.
    n_particles : int
        Number of quasi-particles N >= 2 (default 1e5 as in the paper).
    T0, m, n_sigma2 : float
        Initial temperature (energy units), particle mass, ``n sigma^2``.
    decades, until : float, optional
        Stop when ``T <= T0 10^-decades`` or ``T <= until`` (one of them, default
        ``decades=4``).
    tau_max : float, optional
        Also stop at this time (needed for ``eps = 1``, where T never falls).
    rng : numpy.random.Generator
        Source of the initial velocities and of the kernel's xoshiro256** seed.
    gmax_factor : float
        ``g_max = gmax_factor * v_T`` (Eq. (55): 7).
    points_per_decade : int
        Output times per decade of ``tau``; the grid starts at ``tau = 1e-3 tau0_theory``.
    velocities : ndarray (N, 3), optional
        Start from these velocities instead of a Maxwellian (tests).
    max_collisions_per_particle : float
        Safety stop (default 1e5; the paper's 8 decades take ~1e3): the run ends there with
        ``reached_target = False`` and ``extra["capped"] = True`` (a gas that heats or does
        not cool would otherwise never end).
    progress : callable, optional
        Called as ``progress(tau, T, collisions_per_particle)`` after every output time.
        A KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one by the CLI) between two
        output times ends the run there: the curve so far is returned with
        ``extra["interrupted"] = True``.
    kernel : {"serial", "blocked"}
        ``"serial"`` (default): :mod:`dsmc.kernel`, float64, one core, pairs from all N.
        ``"blocked"``: :mod:`dsmc.blocked`, float32 storage, pairs within cache-sized blocks
        reshuffled every ``reshuffle_every`` collisions per particle, blocks in parallel on
        ``threads`` threads (default all cores); identical results for any thread count.
        ``extra`` then holds ``a2`` (Sonine coefficient at each output after tau = 0),
        ``energy_drift_max``, ``n_blocks``, ``threads``, ``reshuffles``, ``state_bytes``.
    threads, block_size, reshuffle_every : optional
        Blocked kernel only (defaults: all cores, ``dsmc.blocked.BLOCK_SIZE``,
        ``dsmc.blocked.RESHUFFLE_EVERY``; ``reshuffle_every=0`` never reshuffles).

    Returns
    -------
    CoolingRun
        ``tau`` (first entry 0), ``T``, collisions per particle, counters and timing.

    References
    ----------
    Seed paper Sec. 4.3.2, Eqs. (35), (55).
    """
    N = _positive("n_particles", n_particles, integer=True)
    if N < 2:
        raise ParameterError(f"n_particles: need at least 2 particles, got {n_particles!r}")
    if kernel not in ("serial", "blocked"):
        raise ParameterError(f"kernel: 'serial' or 'blocked', got {kernel!r}")
    if N > MAX_PARTICLES[kernel]:
        raise ParameterError(
            f"n_particles: at most {MAX_PARTICLES[kernel]:.0e} with kernel {kernel!r} (memory), "
            f"got {n_particles!r}"
        )
    if kernel == "blocked":
        stepper = blocked.make_stepper(threads, block_size, reshuffle_every)
    elif threads not in (None, 1) or block_size is not None or reshuffle_every is not None:
        raise ParameterError("threads, block_size, reshuffle_every: blocked kernel only")
    T0 = _positive("T0", T0)
    m = _positive("m", m)
    n_sigma2 = _positive("n_sigma2", n_sigma2)
    gmax_factor = _positive("gmax_factor", gmax_factor)
    ppd = _positive("points_per_decade", points_per_decade, integer=True)
    if decades is not None and until is not None:
        raise ParameterError("give either decades or until, not both")
    if until is not None:
        T_stop = _positive("until", until)
        if T_stop >= T0:
            raise ParameterError(f"until: must be below T0 = {T0:g}, got {until!r}")
    else:
        d = 4.0 if decades is None else _positive("decades", decades)
        if d > MAX_DECADES:
            raise ParameterError(f"decades: at most {MAX_DECADES} decades of T, got {decades!r}")
        T_stop = T0 * 10.0 ** (-d)
    if math.log10(T0 / T_stop) > MAX_DECADES:
        raise ParameterError(f"until: at most {MAX_DECADES} decades below T0")
    if tau_max is not None:
        tau_max = _positive("tau_max", tau_max)
    no_cooling = cor.kind == "constant" and abs(cor.eps) == 1.0
    if no_cooling and tau_max is None:
        raise ParameterError("eps = 1 does not cool: give `tau_max`")
    check_speed_range(cor, T0, T_stop, m)

    if velocities is None and kernel == "blocked":
        v = blocked.maxwellian32(N, T0=T0, m=m, rng=rng)
    elif velocities is None:
        v = maxwellian(N, T0=T0, m=m, rng=rng)
    else:
        v = np.array(velocities, dtype=np.float64, order="C")
        if v.shape != (N, 3) or not np.all(np.isfinite(v)):
            raise ParameterError(f"velocities: need a finite array of shape ({N}, 3)")
        T0 = m * float(np.mean(np.sum(v * v, axis=1))) / 3.0
    rs = rng.integers(0, 2**64, size=4, dtype=np.uint64, endpoint=False)
    if not rs.any():
        rs[0] = 1  # xoshiro's all-zero state is a fixed point
    kind, eps_c, beta, codes, params = cor.kernel_args()
    cap = _positive("max_collisions_per_particle", max_collisions_per_particle)
    max_acc = int(min(cap * N / 2.0, 2**62))
    if kernel == "blocked":
        T0_ledger = T0 / m if velocities is None else None  # else: the given v's energy
        gas = stepper(v, seed=int(rs[0]), gmax_factor=gmax_factor, T0_ledger=T0_ledger)
        fstate, icount, v = gas.fstate, gas.icount, None  # the float32 copy is the state
    else:
        fstate = np.array([0.0, 1.0, gmax_factor, 0.0, 0.0])
        icount = np.zeros(3, dtype=np.int64)

    try:
        t_scale = theory.tau0_theory(cor, T0=T0, n_sigma2=n_sigma2, m=m) if not no_cooling else 1.0
    except ParameterError:  # no asymptotic law (a calibration whose gas heats as g -> 0)
        t_scale = math.inf
    if not math.isfinite(t_scale):
        t_scale = 1.0 / (n_sigma2 * math.sqrt(T0 / m))
    tau_first = 1e-3 * t_scale
    taus = [0.0]
    Ts = [T0]
    accs = [0]
    start = time.perf_counter()
    cpu_start = time.process_time()
    lo = math.log10(tau_first)
    reached = False
    interrupted = False
    stop_v2 = -1.0 if no_cooling else T_stop / m
    if kernel == "blocked":

        def step(t_out, stop_v2):
            return gas.advance(
                np.array([t_out]),
                stop_v2=stop_v2,
                kernel_args=(kind, eps_c, beta, codes, params),
                n_sigma2=n_sigma2,
                rescale=rescale,
                max_acc=max_acc,
            )
    else:
        state = (v, rs, fstate, icount)  # the kernel's state, carried from call to call
        law = (kind, eps_c, beta, codes, params, n_sigma2, rescale)

        def step(t_out, stop_v2):
            out_v2 = np.zeros(1)
            out_acc = np.zeros(1, dtype=np.int64)
            nf = kernel_mod._run(*state, np.array([t_out]), stop_v2, *law, out_v2, out_acc, max_acc)
            return nf, out_v2, out_acc

    try:
        while True:
            chunk = 10.0 ** (lo + np.arange(ppd) / ppd)  # one decade of tau
            if tau_max is not None:
                chunk = chunk[chunk < tau_max]
                chunk = np.append(chunk, tau_max) if (len(chunk) < ppd) else chunk
            done = _advance(chunk, step, fstate, N, stop_v2, m, (taus, Ts, accs), progress)
            if done:
                reached = Ts[-1] <= T_stop and not fstate[kernel_mod.F_CAPPED]
                break
            if tau_max is not None and taus[-1] >= tau_max:
                break
            lo += 1.0
            if lo > 300:  # pragma: no cover - guarded by MAX_DECADES
                break
    except KeyboardInterrupt:
        interrupted = True
    run_time = time.perf_counter() - start
    cpu_time = time.process_time() - cpu_start
    acc = np.asarray(accs, dtype=float)
    return CoolingRun(
        tau=np.asarray(taus),
        T=np.asarray(Ts),
        collisions_per_particle=2.0 * acc / N,
        n_particles=N,
        T0=T0,
        m=m,
        n_sigma2=n_sigma2,
        candidates=int(icount[0]),
        accepted=int(icount[1]),
        bound_violations=int(icount[2]),
        max_gn_over_vT=float(fstate[3]),
        gmax_factor_final=float(fstate[2]),
        run_time_s=run_time,
        reached_target=reached,
        cor_label=cor.label,
        cpu_time_s=cpu_time,
        extra={
            "capped": bool(fstate[kernel_mod.F_CAPPED]),
            "interrupted": interrupted,
            "kernel": kernel,
        }
        | (blocked.summary(gas) if kernel == "blocked" else {}),
    )


def _advance(chunk, step, fstate, N, stop_v2, m, curve, progress):
    """Advance the gas through the output times ``chunk``, one kernel call per time (so
    that Ctrl-C and the progress bar act between them); ``step(t_out, stop_v2)`` runs the
    kernel to ``t_out`` and returns ``(filled, out_v2, out_acc)``. Appends to
    ``curve = (taus, Ts, accs)``; True when the run ends (target reached or collision cap)."""
    taus, Ts, accs = curve
    for t_out in chunk:
        nf, out_v2, out_acc = step(t_out, stop_v2)
        if fstate[kernel_mod.F_CAPPED] or nf == 0:
            return True
        taus.append(float(t_out))
        Ts.append(m * float(out_v2[0]))
        accs.append(int(out_acc[0]))
        if progress is not None:
            progress(taus[-1], Ts[-1], 2.0 * accs[-1] / N)
        if out_v2[0] <= stop_v2:
            return True
    return False


def _window(tau, T, window_decades):
    T_end = float(np.min(T))
    sel = (tau > 0) & (T <= T_end * 10.0**window_decades) & (T > 0)
    return sel


def fit_cooling(tau, T, *, T0, window_decades=2.0, k=None):
    """Fit ``T = T0/(1 + tau/tau0)^k`` over the last ``window_decades`` decades of T.

    ``T0`` is fixed (the known initial temperature); ``k`` and ``tau0`` are free, or only
    ``tau0`` when ``k`` is given. Least squares in ``ln T`` (relative errors equal: the
    noise of T is relative). Uncertainties are the fit's standard errors, scaled by the
    residuals; successive DSMC points are correlated, so they are lower bounds — the
    benchmark gives the real seed-to-seed spread.

    Returns
    -------
    dict
        ``k, k_err, tau0, tau0_err, n_points, T_window`` (``k_err = 0`` if ``k`` is given).

    Raises
    ------
    FitError
        Fewer than 4 points in the window, or the fit does not converge.
    """
    tau = np.asarray(tau, dtype=float)
    T = np.asarray(T, dtype=float)
    sel = _window(tau, T, window_decades)
    if sel.sum() < 4:
        raise FitError(
            f"cooling fit: only {int(sel.sum())} points in the last "
            f"{window_decades:g} decades of T; run longer or give more output points"
        )
    x = tau[sel]
    y = np.log(T[sel] / T0)
    lt_guess = math.log(x[0]) - (-y[0]) / (2.0 if k is None else k)
    if k is None:

        def model(xx, kk, lt0):
            return -kk * np.log1p(xx / math.exp(lt0))

        p0 = [-(y[-1] - y[0]) / max(math.log(x[-1] / x[0]), 1e-12), lt_guess]
    else:

        def model(xx, lt0):
            return -k * np.log1p(xx / math.exp(lt0))

        p0 = [lt_guess]
    try:
        popt, pcov = optimize.curve_fit(model, x, y, p0=p0, maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        raise FitError(f"cooling fit did not converge: {exc}") from None
    perr = np.sqrt(np.clip(np.diag(pcov), 0, None)) if np.all(np.isfinite(pcov)) else [math.nan] * 2
    if k is None:
        kk, lt0 = popt
        kerr, lterr = perr
    else:
        kk, lt0, kerr, lterr = k, popt[0], 0.0, perr[0]
    tau0 = math.exp(lt0)
    return {
        "k": float(kk),
        "k_err": float(kerr),
        "tau0": tau0,
        "tau0_err": tau0 * float(lterr),
        "n_points": int(sel.sum()),
        "T_window": [float(T[sel].min()), float(T[sel].max())],
    }


def linear_tau0(tau, T, *, T0, k, window_decades=None, skip_collisions=None, cpp=None):
    """``tau0`` from the slope of ``T^(-1/k)`` against ``tau`` (exact for ``T0/(1+tau/tau0)^k``).

    ``(T0/T)^(1/k) = 1 + tau/tau0``: a straight line whose slope is ``1/tau0``. An
    intercept is fitted too, so an initial transient (the Maxwellian start relaxing to the
    cooling state) shifts the line but not its slope. Points with fewer than
    ``skip_collisions`` collisions per particle (``cpp``) are left out.
    """
    tau = np.asarray(tau, dtype=float)
    T = np.asarray(T, dtype=float)
    sel = tau > 0
    if window_decades is not None:
        sel &= _window(tau, T, window_decades)
    if skip_collisions is not None:
        sel &= np.asarray(cpp) >= skip_collisions
    if sel.sum() < 3:
        raise FitError("linear tau0 fit: fewer than 3 points")
    y = (T0 / T[sel]) ** (1.0 / k)
    slope, _ = np.polyfit(tau[sel], y, 1)
    return 1.0 / slope
