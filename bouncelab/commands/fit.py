"""`bouncelab fit`: the stochastic COR of a ball from (V, eps) data -> a calibration file.

Reads one or more CSV tables with columns ``V_mps`` and ``eps`` (``bouncelab analyse``
output, with an optional ``flag`` column, its ``impacts.parquet`` of an archive, or
``bouncelab simulate`` output), fits the
asymmetric Laplace distribution per speed bin (:func:`model.stats.fit_bins`), the smooth
laws over V (:func:`model.calibrate.calibrate`) and writes the calibration JSON
(schema of :mod:`model.calibration`). ``--plot DIR`` writes the figures of
:mod:`model.figures_stats`.

Rows dropped, each with a count on stdout: rows whose ``flag`` names a measurement
problem (anything but the informational ``eps>1``; ``--keep-flagged`` keeps them), rows
whose V or eps is NaN/empty (e.g. the last impact of a drop has no eps), and rows with
V <= 0 (no impact speed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bouncelab import validate as Val
from bouncelab.errors import ParameterError
from bouncelab.messages import flag_words


def register(sub):
    p = sub.add_parser(
        "fit",
        help="fit the stochastic COR (asymmetric Laplace per V bin, smooth laws) -> calibration",
        description="Fit the asymmetric Laplace distribution of eps in speed bins and smooth "
        "laws eps_max(V) (Pade Eq. (9)), <eps>(V) = 1 - delta V^eta, "
        "sigma_m,p(V) = a V^b; write a calibration JSON for `bouncelab cool`.",
    )
    p.add_argument(
        "data",
        nargs="+",
        metavar="DATA.csv",
        help="tables with columns V_mps, eps (CSV of analyse or simulate, or the "
        "impacts.parquet of analyse on an archive)",
    )
    p.add_argument("--out", required=True, metavar="CALIB.json", help="calibration file to write")
    p.add_argument("--plot", metavar="DIR", help="write the figures (PNG) into DIR")
    p.add_argument("--table", metavar="BINS.csv", help="also write the per-bin fit table")
    p.add_argument(
        "--dV",
        type=float,
        default=0.01,
        help="half-width of the Eq. (10) / running-quantile window, m/s (default 0.01)",
    )
    p.add_argument(
        "--bins",
        default="12",
        help="number of equal-width V bins, or comma-separated edges in m/s (default 12)",
    )
    p.add_argument(
        "--n-boot",
        type=int,
        default=200,
        help="bootstrap resamples per bin (default 200)",
    )
    p.add_argument(
        "--min-samples",
        type=int,
        default=20,
        help="bins with fewer points are reported but not used for the laws",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the bootstrap")
    p.add_argument(
        "--keep-flagged",
        action="store_true",
        help="keep rows whose flag names a measurement problem",
    )
    p.set_defaults(func=run)


def _parse_bins(text):
    text = str(text).strip()
    if "," not in text:
        try:
            n = int(text)
        except ValueError:
            raise ParameterError(
                f"--bins: need a count or comma-separated edges, got {text!r}"
            ) from None
        if not 1 <= n <= 10_000:
            raise ParameterError(f"--bins: the number of bins must be in 1..10000, got {n}")
        return n
    try:
        edges = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ParameterError(f"--bins: edges must be numbers (m/s), got {text!r}") from None
    edges = np.asarray(edges)
    if edges.size < 2 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
        raise ParameterError(
            f"--bins: edges must be at least two finite, increasing speeds in m/s, got {text!r}"
        )
    return edges


def run(args):
    from bouncelab._api.fit import PLOT_NAMES, check_fit_options, fit_pairs, read_tables
    from bouncelab.outputs import OutputPlan, save_figure, write_csv, write_json

    check_fit_options(dV_mps=args.dV, n_boot=args.n_boot, min_samples=args.min_samples)
    Val.check_options(args, Val.SEED_BOUNDS)
    bins = _parse_bins(args.bins)
    plan = OutputPlan(inputs=args.data)
    plan.add(args.out, option="--out")
    plan.add(args.table, option="--table")
    for name in PLOT_NAMES if args.plot else ():
        plan.add(Path(args.plot) / name, option="--plot", formats="plot")
    plan.check()
    V, e, report = read_tables(args.data, keep_flagged=args.keep_flagged)
    # the bootstrap of a bin holds n_boot resamples of its points at once (x ~3 copies)
    Val.check_memory(
        3.0 * 8.0 * args.n_boot * V.size,
        f"{args.n_boot} bootstrap resamples x {V.size} points x 8 B",
        smaller="lower --n-boot",
    )
    for r in report:
        print(
            f"{r['path']}: {r['rows']} rows, {r['flagged']} flagged rows skipped, "
            f"{r['nan']} NaN dropped, {r['nonpositive_V']} with V <= 0 dropped, "
            f"{r['used']} used"
        )
    res = fit_pairs(
        V,
        e,
        report=report,
        bins=bins,
        dV_mps=args.dV,
        n_boot=args.n_boot,
        min_samples=args.min_samples,
        seed=args.seed,
        keep_flagged=args.keep_flagged,
    )
    cal = res.calibration
    ext = cal.get("extrapolation", {})
    if "warnings" in ext:  # the library's words -> the words of the commands
        ext["warnings"] = [flag_words(w, "fit") for w in ext["warnings"]]
    with plan:
        write_json(cal, args.out, plan=plan)
        if args.table:
            write_csv(res.bins.table, args.table, plan=plan)
        if args.plot:
            d = Path(args.plot)
            figs = res.figures()
            for name, fig in figs.items():
                save_figure(fig, d / name, plan=plan)
    _print_summary(cal)
    for warning in cal.get("extrapolation", {}).get("warnings", []):
        print(f"warning: {warning}")
    print(f"calibration written to {args.out}")
    if args.table:
        print(f"per-bin table written to {args.table}")
    if args.plot:
        print(f"figures written to {d}/ ({', '.join(figs)})")
    return 0


def _print_summary(cal):
    src = cal["source"]
    bins = src["bins"]
    flagged = [b for b in bins if b["status"] != "ok"]
    print(
        f"{src['n_points']} impacts, {len(bins)} bins fitted "
        f"({len(flagged)} flagged), {len(src['excluded_bins'])} excluded from the laws; "
        f"V range {cal['V_range_mps'][0]:.4g}..{cal['V_range_mps'][1]:.4g} m/s"
    )
    if src.get("n_outside_bins"):
        print(f"  {src['n_outside_bins']} impacts lie outside the --bins edges (not fitted)")
    for name, law in cal["laws"].items():
        par = ", ".join(
            f"{k} = {v:.6g} ± {law['errors'].get(k, float('nan')):.2g}"
            for k, v in law["params"].items()
        )
        fitinfo = src["laws_fit"][name]
        print(
            f"  {name:8s} {law['form']:10s} {par}   "
            f"(chi2/dof = {fitinfo['chi2']:.1f}/{fitinfo['dof']})"
        )
