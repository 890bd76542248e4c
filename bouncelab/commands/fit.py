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
from bouncelab.errors import FitError, ParameterError
from bouncelab.messages import flag_words

BENIGN_FLAGS = frozenset({"eps>1"})  # analyse's informational flags: the row is a good measurement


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


def _read_csv(p):
    import pandas as pd

    try:
        return pd.read_csv(p, comment="#")
    except pd.errors.EmptyDataError:
        raise ParameterError(f"{p}: empty file (need a header with V_mps, eps)") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as exc:
        raise ParameterError(f"{p}: not a readable CSV table ({exc})") from None


def read_tables(paths, *, keep_flagged=False):
    """Read and clean (V, eps) tables; returns ``(V, eps, report)``.

    ``report`` is one dict per file: ``path, rows, flagged, nan, nonpositive_V, used``.
    Raises :class:`ParameterError` for an unreadable file or missing columns and
    :class:`FitError` when no usable row is left.
    """
    import pandas as pd

    Vs, es, report = [], [], []
    for path in paths:
        p = Path(path)
        if not p.is_file():
            raise ParameterError(f"{p}: no such file")
        if p.suffix.lower() == ".parquet":  # impacts.parquet of `analyse` on an archive
            from bouncelab.archive import read_impacts

            df = read_impacts(p)
        else:
            df = _read_csv(p)
        missing = [c for c in ("V_mps", "eps") if c not in df.columns]
        if missing:
            raise ParameterError(
                f"{p}: missing column(s) {missing}; found {list(df.columns)} "
                "(need V_mps and eps, as written by analyse or simulate)"
            )
        rows = len(df)
        flagged = np.zeros(rows, dtype=bool)
        if "flag" in df.columns and not keep_flagged:
            flags = df["flag"].fillna("").astype(str)
            flagged = np.array(
                [bool({f for f in s.split(";") if f.strip()} - BENIGN_FLAGS) for s in flags],
                dtype=bool,
            )
        V = pd.to_numeric(df["V_mps"], errors="coerce").to_numpy(float)
        e = pd.to_numeric(df["eps"], errors="coerce").to_numpy(float)
        nan = ~(np.isfinite(V) & np.isfinite(e)) & ~flagged
        nonpos = ~flagged & ~nan & ~(V > 0)
        use = ~(flagged | nan | nonpos)
        report.append(
            {
                "path": str(p),
                "rows": rows,
                "flagged": int(flagged.sum()),
                "nan": int(nan.sum()),
                "nonpositive_V": int(nonpos.sum()),
                "used": int(use.sum()),
            }
        )
        Vs.append(V[use])
        es.append(e[use])
    V = np.concatenate(Vs) if Vs else np.empty(0)
    e = np.concatenate(es) if es else np.empty(0)
    if V.size == 0:
        tot = {k: sum(r[k] for r in report) for k in ("rows", "flagged", "nan")}
        hint = " (use --keep-flagged to keep flagged rows)" if tot["flagged"] else ""
        raise FitError(
            f"no usable (V, eps) rows: {tot['rows']} rows, {tot['flagged']} flagged, "
            f"{tot['nan']} NaN{hint}"
        )
    return V, e, report


PLOT_NAMES = ("eps_vs_V.png", "histograms.png", "sigma_r.png", "laws.png", "gof.png")


def run(args):
    from bouncelab.outputs import OutputPlan, save_figure, write_csv, write_json
    from model.calibrate import calibration_from_bins
    from model.stats import fit_bins, running_quantiles, sigma_r

    if not (np.isfinite(args.dV) and args.dV > 0):
        raise ParameterError(f"--dV: must be > 0 (m/s), got {args.dV}")
    Val.check_options(args, Val.SEED_BOUNDS)
    if args.n_boot < 20:
        raise ParameterError(f"--n-boot: need >= 20 resamples for usable errors, got {args.n_boot}")
    if args.min_samples < 5:
        raise ParameterError(f"--min-samples: must be >= 5, got {args.min_samples}")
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
    if args.n_boot > 1_000_000:
        raise ParameterError(
            f"--n-boot: at most 1e6 resamples (more do not sharpen an error), got {args.n_boot}"
        )
    for r in report:
        print(
            f"{r['path']}: {r['rows']} rows, {r['flagged']} flagged rows skipped, "
            f"{r['nan']} NaN dropped, {r['nonpositive_V']} with V <= 0 dropped, "
            f"{r['used']} used"
        )
    rng = np.random.default_rng(args.seed)
    source = {
        "files": report,
        "seed": args.seed,
        "keep_flagged": bool(args.keep_flagged),
        "command": "bouncelab fit",
    }
    binfits = fit_bins(V, e, bins=bins, n_boot=args.n_boot, rng=rng, min_samples=args.min_samples)
    cal = calibration_from_bins(
        binfits, V, e, dV=args.dV, n_boot=args.n_boot, min_samples=args.min_samples, source=source
    )
    ext = cal.get("extrapolation", {})
    if "warnings" in ext:  # the library's words -> the words of the commands
        ext["warnings"] = [flag_words(w, "fit") for w in ext["warnings"]]
    with plan:
        write_json(cal, args.out, plan=plan)
        if args.table:
            write_csv(binfits.table, args.table, plan=plan)
        if args.plot:
            from model import figures_stats as fs

            d = Path(args.plot)
            q = running_quantiles(V, e, dV_mps=args.dV)
            s = sigma_r(V, e, dV_mps=args.dV)
            figs = {
                "eps_vs_V.png": fs.eps_vs_speed_figure(V, e, q),
                "histograms.png": fs.bin_histograms_figure(V, e, binfits),
                "sigma_r.png": fs.sigma_r_figure(s, binfits=binfits, dV_mps=args.dV),
                "laws.png": fs.laws_figure(binfits, cal),
                "gof.png": fs.gof_figure(V, e, binfits),
            }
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
