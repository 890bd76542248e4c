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

from bouncelab import validate as V
from bouncelab.errors import ResourceError
from bouncelab.messages import flag_words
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
    from bouncelab._api.cool import cool
    from dsmc.compare import CoolingSettings, check_run, cor_law

    settings = CoolingSettings(
        n_particles=args.particles,
        decades=args.decades,
        until_T=args.until,
        until_tau=args.until_tau,
        window_decades=args.window,
        kernel=args.kernel,
        threads=args.threads,
    )
    settings.check_stop()
    V.check_options(
        args,
        {
            "until": (0.0, None, True, "T0 = 1"),
            "until_tau": (0.0, None, True, "a time in 1/(n sigma^2 sqrt(T0/m))"),
            **V.SEED_BOUNDS,
        },
    )
    settings.check()
    calib_file = args.cor.partition(":")[2] if args.cor.lower().startswith("stochastic") else ""
    plan = OutputPlan(inputs=[calib_file] if calib_file else [])
    plan.add(args.out, option="--out")
    plan.add(args.plot, option="--plot", formats="plot")
    plan.check()
    cor = cor_law(args.cor, extrapolate=args.extrapolate)
    per_particle = 24.0 if args.kernel == "blocked" else 48.0  # float32 + buffer / float64 x2
    V.check_memory(
        per_particle * args.particles,
        f"{args.particles} particles x 3 velocities ({per_particle:g} B each)",
        smaller="lower --particles",
    )
    cpp, total = check_run(cor, settings, spec=args.cor)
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
    bar, progress = _progress_bar(cpp)
    try:
        result = cool(
            cor,
            particles=args.particles,
            decades=args.decades,
            until_T=args.until,
            until_tau=args.until_tau,
            window_decades=args.window,
            seed=args.seed,
            threads=args.threads,
            kernel=args.kernel,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    res, summary, df = result.run, result.summary, result.curve
    interrupted = res.extra.get("interrupted", False)
    # the library's notes name parameters; this tool's options name them here
    summary["fit_note"] = flag_words(summary["fit_note"], "cool")
    summary["out"] = args.out
    V.check_finite_table(df[["tau", "T", "collisions_per_particle"]], what="the cooling curve")
    with plan:
        write_csv(df, args.out, plan=plan, float_format="%.10g")
        if args.plot:
            save_figure(result.plot(), args.plot, plan=plan)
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
