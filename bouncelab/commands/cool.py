"""`bouncelab cool`: DSMC of a cooling granular gas with a constant, viscoelastic or stochastic COR.

    bouncelab cool --cor constant:0.9 | viscoelastic[:BETA] | stochastic[:calib.json]
                   [--particles N] [--decades D | --until T] [--until-tau TAU] [--seed S]
                   [--threads N] [--kernel blocked|serial]
                   --out T.csv [--plot fig.png] [--json]

Writes ``T.csv`` (columns ``tau, T, collisions_per_particle, T_theory``) atomically, prints
a summary (or, with ``--json``, one JSON object) and optionally the seed paper's Fig. 12.
Units: ``m = 1``, ``n sigma^2 = 1``, ``T0 = 1`` (see :mod:`dsmc.theory`); ``eps`` laws are
evaluated at the pair's normal relative speed ``g_n`` read as m/s.

The late-time exponent ``k`` (with ``tau0``) is fitted as ``T0/(1 + tau/tau0)^k`` over the
last ``--window`` decades of T (default the last two), ``T0`` fixed; ``tau0_fixed_k`` is the
same fit with ``k = k_theory`` (the prefactor measurement). ``k_theory`` is the asymptotic
exponent ``2/(1 + eta)``, ``tau0_theory`` the leading-order time scale; ``k_theory_window``,
``tau0_theory_window`` and ``tau0_fixed_k_theory_window`` are the same fits applied to the
numeric kinetic theory curve over the same window (the like-for-like comparison).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pandas as pd

from bouncelab import validate as V
from bouncelab.errors import FitError, ParameterError, ResourceError
from bouncelab.outputs import OutputPlan, save_figure, to_json, write_csv
from model.constants import PAPER_BETA

# collisions per second assumed for the time estimate: the slowest law (stochastic) measured
# 1.5e6-2.0e6/s on the 2-core development machine under load (N = 2e4..1e5, numba cache
# warm); constant eps is ~10x faster, so the estimate is an upper bound
RATE_COLLISIONS_PER_S = 1.5e6
MAX_COLLISIONS = 9e7  # ~1 min at that rate: a larger run needs --force


def register(sub):
    p = sub.add_parser(
        "cool",
        help="DSMC of the homogeneous cooling state (T(tau), exponent, Fig. 12)",
        description="Direct simulation Monte Carlo of a granular gas cooling freely, with a "
        "constant, viscoelastic (Eq. (9)) or stochastic (Eq. (47)) COR.",
    )
    p.add_argument(
        "--cor",
        required=True,
        metavar="LAW",
        help=f"constant:EPS (-1 < EPS <= 1) | viscoelastic[:BETA] (default {PAPER_BETA}) | "
        "stochastic[:CALIBRATION.json] (default: the seed paper's)",
    )
    p.add_argument(
        "--particles",
        type=int,
        default=100_000,
        metavar="N",
        help="number of quasi-particles (default 100000)",
    )
    stop = p.add_mutually_exclusive_group()
    stop.add_argument(
        "--decades", type=float, metavar="D", help="run until T has fallen by D decades (default 4)"
    )
    stop.add_argument("--until", type=float, metavar="T", help="run until T <= this (T0 = 1)")
    p.add_argument(
        "--until-tau",
        type=float,
        metavar="TAU",
        help="also stop at this time (required for constant:1, which does not cool)",
    )
    p.add_argument(
        "--window",
        type=float,
        default=2.0,
        metavar="DECADES",
        help="fit the exponent over the last DECADES decades of T (default 2)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--extrapolate",
        choices=("none", "clamp"),
        default="none",
        help="stochastic COR outside the calibrated speed range: 'none' uses the laws as "
        "fitted and refuses the run where they become unphysical (default); 'clamp' holds "
        "every law at its value at the nearer end of the range",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help=f"run even if the estimate exceeds {MAX_COLLISIONS:g} collisions",
    )
    p.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="threads of the blocked kernel (default: all cores); results do not depend on N",
    )
    p.add_argument(
        "--kernel",
        choices=("blocked", "serial"),
        default="blocked",
        help="blocked: cache-sized blocks in parallel, float32 (default); serial: the "
        "one-core float64 kernel",
    )
    p.add_argument("--out", required=True, metavar="T.csv", help="CSV of T(tau) to write")
    p.add_argument("--plot", metavar="FIG.png", help="also write Fig. 12 (PNG, PDF, SVG)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run)


def parse_cor(spec, *, extrapolate="none"):
    """``constant:EPS``, ``viscoelastic[:BETA]`` or ``stochastic[:FILE]`` -> CorModel."""
    from dsmc import laws
    from model.calibration import load_calibration, paper_calibration

    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError("--cor: give constant:EPS, viscoelastic[:BETA] or stochastic[:FILE]")
    kind, _, arg = spec.strip().partition(":")
    kind = kind.lower()
    if kind == "constant":
        if not arg:
            raise ParameterError("--cor constant needs a value, e.g. constant:0.9")
        try:
            eps = float(arg)
        except ValueError:
            raise ParameterError(f"--cor constant:{arg}: {arg!r} is not a number") from None
        if not math.isfinite(eps):
            raise ParameterError(f"--cor constant:{arg}: must be finite")
        return laws.constant(eps)
    if kind == "viscoelastic":
        if not arg:
            return laws.viscoelastic()
        try:
            beta = float(arg)
        except ValueError:
            raise ParameterError(f"--cor viscoelastic:{arg}: {arg!r} is not a number") from None
        if not (math.isfinite(beta) and 0 <= beta <= 1):
            raise ParameterError(
                f"--cor viscoelastic:{arg}: beta must be in [0, 1] s^(1/5) m^(-1/5) "
                f"(a steel ball has {PAPER_BETA})"
            )
        return laws.viscoelastic(beta)
    if kind == "stochastic":
        calib = paper_calibration() if not arg else load_calibration(arg)
        if arg:
            calib["source"].setdefault("file", arg)
        if extrapolate == "clamp":
            calib["extrapolation"]["mode"] = "clamp"
        return laws.stochastic(calib)
    raise ParameterError(
        f"--cor: unknown law {kind!r}; use constant:EPS, viscoelastic[:BETA] or stochastic[:FILE]"
    )


def summarise(run_, cor, *, window=2.0):
    """Fits and theory for a :class:`dsmc.cooling.CoolingRun` (the numbers ``cool`` reports)."""
    from dsmc import cooling, theory

    T0 = run_.T0
    out = {"cor": cor.label, "n_particles": run_.n_particles}
    notes = []
    try:
        T_th = theory.theory_temperature(run_.tau, cor, T0=T0, n_sigma2=run_.n_sigma2, m=run_.m)
    except ParameterError as exc:
        T_th = np.full_like(run_.T, np.nan)
        notes.append(f"no theory curve: {exc}")
    cools = not (cor.kind == "constant" and abs(cor.eps) == 1.0)
    k_th = tau0_th = k_ald = math.nan
    if not cools:
        k_th, tau0_th, k_ald = 0.0, math.inf, 0.0
    else:
        try:
            k_th = theory.exponent_theory(cor)
            tau0_th = theory.tau0_theory(cor, T0=T0, n_sigma2=run_.n_sigma2, m=run_.m)
        except ParameterError as exc:
            notes.append(str(exc))
        try:
            k_ald = theory.exponent_theory(cor, from_ald=True)
        except ParameterError as exc:
            notes.append(str(exc))
    out["k_theory"] = k_th
    # propagated from the calibration's standard error of eta (mean law), if it has one
    out["k_theory_err"] = 0.0
    if cor.kind == "stochastic":
        mean = cor.calibration["laws"]["mean"]
        e_eta = mean.get("errors", {}).get("eta")
        clamped = cor.calibration.get("extrapolation", {}).get("mode") == "clamp"
        if "eta" in mean["params"] and e_eta is not None and not clamped:
            out["k_theory_err"] = 2.0 * e_eta / (1.0 + mean["params"]["eta"]) ** 2
    out["k_theory_ald"] = k_ald  # asymptotic limit of the sampled ALD (may differ, see laws)
    out["tau0_theory"] = tau0_th
    keys = (
        "k",
        "k_err",
        "tau0",
        "tau0_err",
        "tau0_fixed_k",
        "tau0_fixed_k_err",
        "k_theory_window",
        "tau0_theory_window",
        "tau0_fixed_k_theory_window",
    )
    out.update(dict.fromkeys(keys, math.nan))
    out["fit_window_T"] = None
    out["fit_note"] = ""
    if cools:
        try:
            f = cooling.fit_cooling(run_.tau, run_.T, T0=T0, window_decades=window)
            out.update(
                k=f["k"],
                k_err=f["k_err"],
                tau0=f["tau0"],
                tau0_err=f["tau0_err"],
                fit_window_T=f["T_window"],
            )
            out["fit_note"] = (
                f"T0/(1+tau/tau0)^k fitted over the last {window:g} decades of T "
                f"({f['n_points']} points), T0 fixed"
            )
            if not math.isfinite(k_th) or not np.all(np.isfinite(T_th)):
                raise FitError("; ".join(notes))
            fk = cooling.fit_cooling(run_.tau, run_.T, T0=T0, window_decades=window, k=k_th)
            ft = cooling.fit_cooling(run_.tau, T_th, T0=T0, window_decades=window)
            ftk = cooling.fit_cooling(run_.tau, T_th, T0=T0, window_decades=window, k=k_th)
            out.update(
                k=f["k"],
                k_err=f["k_err"],
                tau0=f["tau0"],
                tau0_err=f["tau0_err"],
                tau0_fixed_k=fk["tau0"],
                tau0_fixed_k_err=fk["tau0_err"],
                k_theory_window=ft["k"],
                tau0_theory_window=ft["tau0"],
                tau0_fixed_k_theory_window=ftk["tau0"],
                fit_window_T=f["T_window"],
            )
            if abs(ft["k"] - k_th) > 0.02:
                notes.append(
                    f"the theory curve's exponent over this window ({ft['k']:.4f}) is "
                    f"not yet the asymptotic {k_th:.4f}: compare k with k_theory_window"
                )
        except FitError as exc:
            notes.append(str(exc))
    if cor.kind == "stochastic":
        # typical normal relative speed <|g_n|> = sqrt(2/pi) v_T = sqrt(4T/(pi m)), start and end
        g_hi = math.sqrt(4.0 * T0 / (math.pi * run_.m))
        g_lo = math.sqrt(4.0 * float(run_.T[-1]) / (math.pi * run_.m))
        lo, hi = cor.calibration["V_range_mps"]
        out["typical_gn_range"] = [g_lo, g_hi]
        if g_lo < lo or g_hi > hi:
            how = (
                "clamped to the range's end values (--extrapolate clamp)"
                if cor.calibration.get("extrapolation", {}).get("mode") == "clamp"
                else "extrapolated"
            )
            notes.append(
                f"typical normal speeds {g_lo:.3g}..{g_hi:.3g} leave the calibrated range "
                f"V = {lo:g}..{hi:g} m/s: the laws are {how}"
            )
    if notes:
        out["fit_note"] = "; ".join([out["fit_note"], *notes]).strip("; ")
    out.update(
        T_final=float(run_.T[-1]),
        tau_final=float(run_.tau[-1]),
        decades_reached=float(math.log10(T0 / run_.T[-1])) if run_.T[-1] > 0 else math.inf,
        reached_target=bool(run_.reached_target),
        capped=bool(run_.extra.get("capped")),
        collisions_per_particle=float(run_.collisions_per_particle[-1]),
        accepted=run_.accepted,
        candidates=run_.candidates,
        accepted_per_s=run_.accepted_per_s,
        candidates_per_s=run_.candidates_per_s,
        accepted_per_cpu_s=run_.accepted_per_cpu_s,
        cpu_time_s=run_.cpu_time_s,
        bound_violations=run_.bound_violations,
        bound_violation_fraction=run_.violation_fraction,
        gmax_factor_final=run_.gmax_factor_final,
        run_time_s=run_.run_time_s,
        kernel=run_.extra.get("kernel", "serial"),
        threads=run_.extra.get("threads", 1),
        max_rel_dev_from_theory=float(np.max(np.abs(run_.T / T_th - 1.0))),
    )
    return out, T_th


def _estimate(cor, args):
    """``(collisions per particle, total collisions)`` the run needs (Maxwellian estimate)."""
    from dsmc import cooling

    if args.until is not None:
        T_stop = args.until
    else:
        T_stop = 10.0 ** (-(4.0 if args.decades is None else args.decades))
    cpp = cooling.collisions_needed(cor, T0=1.0, T_stop=T_stop)
    if args.until_tau is not None and not math.isfinite(cpp):
        # bounded by time: collision rate of the initial gas 4 sqrt(pi) n sigma^2 sqrt(T0/m)
        cpp = 4.0 * math.sqrt(math.pi) * args.until_tau
    return cpp, 0.5 * cpp * args.particles


def _progress_bar(total_cpp):
    from tqdm import tqdm

    if not sys.stderr.isatty():
        return None, None
    bar = tqdm(
        total=round(total_cpp, 1) if math.isfinite(total_cpp) else None,
        desc="cool",
        unit="coll/particle",
        file=sys.stderr,
    )

    def progress(tau, T, cpp):
        bar.n = round(min(cpp, bar.total or cpp), 1)
        bar.set_postfix_str(f"T = {T:.3g}, tau = {tau:.3g}", refresh=False)
        bar.refresh()

    return bar, progress


def run(args):
    from dsmc import blocked, cooling

    if args.decades is not None and not (0 < args.decades <= cooling.MAX_DECADES):
        raise ParameterError(
            f"--decades: must be in (0, {cooling.MAX_DECADES}], got {args.decades:g}"
        )
    if args.until is not None and not (10.0**-cooling.MAX_DECADES <= args.until < 1):
        raise ParameterError(
            f"--until: must be a temperature in [1e-{cooling.MAX_DECADES}, 1) (T0 = 1), "
            f"got {args.until:g}"
        )
    V.check_options(
        args,
        {
            "until": (0.0, None, True, "T0 = 1"),
            "until_tau": (0.0, None, True, "a time in 1/(n sigma^2 sqrt(T0/m))"),
            **V.SEED_BOUNDS,
        },
    )
    if not (math.isfinite(args.window) and 0 < args.window <= 30):
        raise ParameterError(f"--window: must be > 0 decades (at most 30), got {args.window:g}")
    n_max = cooling.MAX_PARTICLES[args.kernel]
    if not 2 <= args.particles <= n_max:
        raise ParameterError(
            f"--particles: need 2..{n_max:.0e} with --kernel {args.kernel} (memory), "
            f"got {args.particles}"
        )
    n_cores = blocked.max_threads()
    if args.threads is not None and not (1 <= args.threads <= n_cores):
        raise ParameterError(f"--threads: must be in 1..{n_cores}, got {args.threads}")
    calib_file = args.cor.partition(":")[2] if args.cor.lower().startswith("stochastic") else ""
    plan = OutputPlan(inputs=[calib_file] if calib_file else [])
    plan.add(args.out, option="--out")
    plan.add(args.plot, option="--plot", formats="plot")
    plan.check()
    cor = parse_cor(args.cor, extrapolate=args.extrapolate)
    per_particle = 24.0 if args.kernel == "blocked" else 48.0  # float32 + buffer / float64 x2
    V.check_memory(
        per_particle * args.particles,
        f"{args.particles} particles x 3 velocities ({per_particle:g} B each)",
        smaller="lower --particles",
    )
    T_stop = args.until if args.until is not None else 10.0 ** -(args.decades or 4.0)
    try:
        cooling.check_speed_range(cor, 1.0, T_stop, 1.0)
    except ParameterError as exc:
        raise ParameterError(
            f"--cor {args.cor}: {exc} [options: --extrapolate clamp, or --decades/--until]"
        ) from None
    cpp, total = _estimate(cor, args)
    if not math.isfinite(total):
        raise ResourceError(
            f"{cor.label}: the gas does not cool down to the target temperature (<1 - eps^2> "
            "<= 0 on the way); give --until-tau to bound the run"
        )
    eta_s = total / RATE_COLLISIONS_PER_S
    estimate = (
        f"estimate {cpp:.3g} collisions per particle, {total:.3g} collisions "
        f"(~{eta_s:.3g} s at ~{RATE_COLLISIONS_PER_S:.2g} collisions/s)"
    )
    if total > MAX_COLLISIONS and not args.force:
        raise ResourceError(
            f"{estimate}: more than the budget of {MAX_COLLISIONS:g} collisions; lower "
            "--particles or --decades, or give --force"
        )
    print(f"bouncelab cool: {estimate}", file=sys.stderr)
    rng = np.random.default_rng(args.seed)
    bar, progress = _progress_bar(cpp)
    try:
        res = cooling.run_cooling(
            cor,
            n_particles=args.particles,
            decades=args.decades,
            until=args.until,
            tau_max=args.until_tau,
            rng=rng,
            progress=progress,
            kernel=args.kernel,
            threads=args.threads,
        )
    finally:
        if bar is not None:
            bar.close()
    interrupted = res.extra.get("interrupted", False)
    if interrupted and len(res.T) < 2:
        raise KeyboardInterrupt
    summary, T_th = summarise(res, cor, window=args.window)
    summary["seed"] = args.seed
    summary["out"] = args.out
    df = pd.DataFrame(
        {
            "tau": res.tau,
            "T": res.T,
            "collisions_per_particle": res.collisions_per_particle,
            "T_theory": T_th,
        }
    )
    V.check_finite_table(df[["tau", "T", "collisions_per_particle"]], what="the cooling curve")
    with plan:
        write_csv(df, args.out, plan=plan, float_format="%.10g")
        if args.plot:
            _plot(res, summary, T_th, cor, args, plan)
    if args.plot:
        summary["plot"] = args.plot
    _print_summary(summary, res, args)
    if interrupted:
        print(
            f"bouncelab cool: interrupted at T = {res.T[-1]:.4g}: wrote the curve so far to "
            f"{args.out}",
            file=sys.stderr,
        )
        return 130
    return 0


def _plot(res, summary, T_th, cor, args, plan):
    from dsmc import figures

    fig = figures.cooling_figure(
        res.tau,
        res.T,
        T_theory=T_th,
        T0=res.T0,
        k_fit=None if math.isnan(summary["k"]) else summary["k"],
        tau0_fit=None if math.isnan(summary["tau0"]) else summary["tau0"],
        label=f"DSMC, N = {res.n_particles}",
        title=cor.label,
    )
    save_figure(fig, args.plot, plan=plan)


def _print_summary(summary, res, args):
    from dsmc import cooling

    if args.json:
        clean = {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in summary.items()
        }  # strict JSON: no NaN/Infinity
        print(to_json(clean, indent=None))
    else:
        s = summary
        lines = [
            f"bouncelab cool: {s['cor']}, N = {s['n_particles']}, seed {s['seed']}",
            f"  T fell by {s['decades_reached']:.2f} decades to T = {s['T_final']:.4g} at "
            f"tau = {s['tau_final']:.4g} "
            f"({s['collisions_per_particle']:.1f} collisions per particle)",
            f"  k = {s['k']:.4f} +- {s['k_err']:.2g} (fit), theory {s['k_theory']:.4f} "
            f"+- {s['k_theory_err']:.2g} "
            f"(same window on theory curve: {s['k_theory_window']:.4f}; "
            f"asymptote of the sampled ALD: {s['k_theory_ald']:.4f})",
            f"  tau0 = {s['tau0']:.4g} +- {s['tau0_err']:.2g} (theory curve, same fit: "
            f"{s['tau0_theory_window']:.4g}); with k = k_theory: {s['tau0_fixed_k']:.4g} "
            f"(theory curve: {s['tau0_fixed_k_theory_window']:.4g}, "
            f"leading order: {s['tau0_theory']:.4g})",
            f"  {s['fit_note']}",
            f"  max |T/T_theory - 1| = {s['max_rel_dev_from_theory']:.2e}",
            f"  bound violations: {s['bound_violations']} of {s['candidates']} candidates "
            f"({s['bound_violation_fraction']:.2e})",
            f"  {s['accepted']} collisions in {s['run_time_s']:.2f} s = "
            f"{s['accepted_per_s']:.3g} collisions/s ({s['candidates_per_s']:.3g} candidates/s; "
            f"{s['kernel']} kernel, {s['threads']} thread(s))",
            f"  wrote {args.out}" + (f" and {args.plot}" if args.plot else ""),
        ]
        if s["capped"]:
            lines.append(
                "  warning: stopped at the safety limit of "
                f"{cooling.MAX_COLLISIONS_PER_PARTICLE:g} collisions per particle"
            )
        elif not res.reached_target and args.until_tau is None:
            lines.append("  warning: the target temperature was not reached")
        print("\n".join(lines), file=sys.stdout)
