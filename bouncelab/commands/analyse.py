"""`bouncelab analyse`: impact times, impact speeds and the COR of every bounce.

    bouncelab analyse REC [REC ...] --out DIR [--plot] [--report] [--channel N]
                      [--method aic|threshold|xcorr]
                      [--g 9.81] [detector options] [--json]

Per recording ``<stem>.csv`` (one row per impact, columns of
:data:`acoustics.pipeline.TABLE_COLUMNS`, empty cells where undefined), ``<stem>.json``
(summary) and with ``--plot`` ``<stem>.png`` (waveform with the impacts, eps against V
with running median and 5 %/95 % quantiles); with ``--report`` ``<stem>.html`` (every pick,
:mod:`acoustics.report`) and for several recordings ``index.html``. All files are written
atomically; inputs are only read.

Hook for drag-corrected speeds: :func:`add_speed_options` adds
``--ball-mass KG --ball-radius M [--air-density] [--air-viscosity] [--drag-coefficient]``
to the parser and :func:`speed_hooks` turns the parsed options into the pair
``(speed_from_dtau, launch_speed_from_dtau)`` of callables (``dtau_s -> speed in m/s``:
the impact speed at the end of a flight and the launch speed at its start) that
:func:`acoustics.sequence.impact_table` uses for ``V_mps`` and ``eps`` (errors
propagated through them); ``(None, None)`` is the drag-free Eq. (2). The summary
records ``speed_model``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from bouncelab import validate as V
from bouncelab.errors import BounceLabError, ParameterError


def add_speed_options(p) -> None:
    """Options of the speed model: air drag on the ball (model/drag.py)."""
    g = p.add_argument_group(
        "air drag (flight model with drag instead of Eq. (2); give mass and radius)"
    )
    g.add_argument(
        "--ball-mass",
        type=float,
        dest="ball_mass",
        metavar="KG",
        help="ball mass in kg (e.g. 0.0027 for a ping-pong ball)",
    )
    g.add_argument(
        "--ball-radius",
        type=float,
        dest="ball_radius",
        metavar="M",
        help="ball radius in m (e.g. 0.02)",
    )
    g.add_argument(
        "--air-density",
        type=float,
        dest="air_density",
        metavar="KGPM3",
        help="air density in kg/m^3 (default 1.2)",
    )
    g.add_argument(
        "--air-viscosity",
        type=float,
        dest="air_viscosity",
        metavar="PAS",
        help="dynamic viscosity of air in Pa s (default 1.81e-5)",
    )
    g.add_argument(
        "--ball-mass-err",
        type=float,
        dest="ball_mass_err",
        metavar="KG",
        help="1-sigma error of --ball-mass, propagated to V_err_mps and eps_err",
    )
    g.add_argument(
        "--ball-radius-err",
        type=float,
        dest="ball_radius_err",
        metavar="M",
        help="1-sigma error of --ball-radius, propagated to V_err_mps and eps_err",
    )
    g.add_argument(
        "--drag-coefficient",
        type=float,
        dest="drag_coefficient",
        metavar="CD",
        help="quadratic drag coefficient C_d (default 0.47)",
    )


def speed_variants(args) -> list:
    """The drag maps with the mass or the radius at +1 sigma (``--ball-*-err``)."""
    errs = {k: getattr(args, f"ball_{k}_err", None) for k in ("mass", "radius")}
    if all(v is None for v in errs.values()):
        return []
    if getattr(args, "ball_mass", None) is None or getattr(args, "ball_radius", None) is None:
        raise ParameterError("--ball-mass-err/--ball-radius-err need --ball-mass and --ball-radius")
    out = []
    for k, e in errs.items():
        if e is None:
            continue
        if not (math.isfinite(e) and e >= 0):
            raise ParameterError(f"--ball-{k}-err must be >= 0, got {e!r}")
        moved = argparse.Namespace(**vars(args))
        setattr(moved, f"ball_{k}", getattr(args, f"ball_{k}") + e)
        speed, launch, _ = speed_hooks(moved)
        out.append((speed, launch))
    return out


def speed_hooks(args) -> tuple:
    """``(speed_from_dtau, launch_speed_from_dtau, description)`` from the parsed options.

    Default: ``(None, None, "Eq. (2), no drag")``. With ``--ball-mass`` and
    ``--ball-radius``: the exact vertical flight with linear + quadratic drag
    (:func:`model.drag.flight_speed_maps`).
    """
    mass = getattr(args, "ball_mass", None)
    radius = getattr(args, "ball_radius", None)
    air = {k: getattr(args, k, None) for k in ("air_density", "air_viscosity", "drag_coefficient")}
    if mass is None and radius is None:
        given = [f"--{k.replace('_', '-')}" for k, v in air.items() if v is not None]
        if given:
            raise ParameterError(f"{', '.join(given)} need --ball-mass and --ball-radius")
        return None, None, "Eq. (2), no drag"
    if mass is None or radius is None:
        raise ParameterError("the drag correction needs both --ball-mass KG and --ball-radius M")
    from model.drag import check_ball_density, drag_constants, flight_speed_maps

    kw = {
        "air_density_kgpm3": air["air_density"],
        "viscosity_Pas": air["air_viscosity"],
        "drag_coefficient": air["drag_coefficient"],
    }
    kw = {k: v for k, v in kw.items() if v is not None}
    k1, k2 = drag_constants(mass_kg=mass, radius_m=radius, **kw)
    try:
        check_ball_density(mass_kg=mass, radius_m=radius)
    except ParameterError as exc:
        raise ParameterError(f"--ball-mass {mass:g} --ball-radius {radius:g}: {exc}") from None
    speed, launch = flight_speed_maps(k1=k1, k2=k2, g=args.g)
    desc = (
        f"flight with air drag (model/drag.py): mass {mass:g} kg, radius {radius:g} m, "
        f"k1 = {k1:.6g} 1/s, k2 = {k2:.6g} 1/m"
    )
    return speed, launch, desc


def register(sub):
    p = sub.add_parser(
        "analyse",
        help="impact times, speeds and COR of every bounce in recordings",
        description="Detect the impacts in each recording (WAV/FLAC/OGG), split them into "
        "drop sequences and compute V_i = (g/2) dtau_i and "
        "eps_i = dtau_{i+1}/dtau_i with their uncertainties (seed paper Eq. (2)).",
    )
    p.add_argument("recordings", nargs="+", metavar="REC", help="recording file(s)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--plot", action="store_true", help="also write <stem>.png")
    p.add_argument(
        "--report",
        action="store_true",
        help="also write <stem>.html showing every pick (and index.html for several files)",
    )
    p.add_argument(
        "--channel",
        type=int,
        default=None,
        metavar="N",
        help="channel index from 0 (default: the most impulsive channel)",
    )
    p.add_argument(
        "--method",
        choices=("aic", "threshold", "xcorr"),
        default="aic",
        help="onset timing: 'aic' precise (default), 'threshold' fast, "
        "'xcorr' relative to a template impact",
    )
    p.add_argument(
        "--g",
        type=float,
        default=9.81,
        metavar="MPS2",
        help="gravitational acceleration in m/s^2 (default 9.81)",
    )
    p.add_argument(
        "--split",
        choices=("track", "gap"),
        default="track",
        help="sequence building: 'track' bouncing chains, rejecting echoes and "
        "clicks (default); 'gap' every detection is an impact",
    )
    d = p.add_argument_group("detector options")
    d.add_argument(
        "--highpass-Hz",
        type=float,
        dest="highpass_Hz",
        metavar="HZ",
        help="high-pass cut-off (default 1000)",
    )
    d.add_argument(
        "--ratio-min",
        type=float,
        dest="ratio_min",
        metavar="R",
        help="power jump that triggers an onset (default 10)",
    )
    d.add_argument(
        "--snr-min",
        type=float,
        dest="snr_min",
        metavar="R",
        help="power over the noise floor needed (default 10)",
    )
    d.add_argument(
        "--min-interval-s",
        type=float,
        dest="min_interval_s",
        metavar="S",
        help="shortest flight resolved (default 0.0025)",
    )
    d.add_argument(
        "--error-method",
        choices=("shift", "bootstrap"),
        default="shift",
        help="tau_err_s: 'shift' sub-sample shifts + least-squares noise (default, fast); "
        "'bootstrap' re-picks with resampled local background (acoustics/uncertainty.py)",
    )
    d.add_argument(
        "--n-boot",
        type=int,
        default=40,
        metavar="N",
        help="bootstrap replicates per impact (default 40: sigma to ~11 %%)",
    )
    d.add_argument(
        "--guided-pfa",
        type=float,
        dest="guided_pfa",
        metavar="P",
        help="false-alarm probability per window of the guided search (default 0.001)",
    )
    d.add_argument(
        "--no-guided",
        action="store_false",
        dest="guided",
        default=None,
        help="no guided search where each drop predicts its next bounce",
    )
    d.add_argument(
        "--adaptive-highpass",
        action="store_true",
        dest="adaptive_highpass",
        default=None,
        help="lower the high-pass for impacts that ring below 1 kHz (from the first 30 s)",
    )
    p.add_argument("--json", action="store_true", help="print the summaries as JSON on stdout")
    p.add_argument(
        "--allow-truncated",
        action="store_true",
        help="analyse the part present of a WAV cut short (default: an error)",
    )
    add_speed_options(p)
    p.set_defaults(func=run)


def _detector_options(args) -> dict:
    opts = {}
    for name in (
        "highpass_Hz",
        "ratio_min",
        "snr_min",
        "min_interval_s",
        "guided_pfa",
        "guided",
        "adaptive_highpass",
    ):
        v = getattr(args, name, None)
        if v is not None:
            opts[name] = v
    opts["error_method"] = getattr(args, "error_method", "shift")
    opts["n_boot"] = getattr(args, "n_boot", 40)
    return opts


def plan_outputs(path: Path, out: Path, args, inputs):
    """The :class:`bouncelab.outputs.OutputPlan` of one recording (CSV, JSON, PNG)."""
    from bouncelab.outputs import OutputPlan

    plan = OutputPlan(inputs=inputs)
    stem = path.stem
    plan.add(out / f"{stem}.csv", option="--out")
    plan.add(out / f"{stem}.json", option="--out")
    if args.plot:
        plan.add(out / f"{stem}.png", option="--plot", formats="plot")
    if args.report:
        plan.add(out / f"{stem}.html", option="--report")
    return plan


def _analyse_one(path: Path, out: Path, args, hooks, plan) -> dict:
    from acoustics import io
    from acoustics.pipeline import analyse_recording
    from bouncelab.outputs import save_figure, write_csv, write_json, write_text

    speed, launch, speed_desc = hooks
    table, summary = analyse_recording(
        path,
        channel=args.channel,
        method=args.method,
        g_mps2=args.g,
        split=args.split,
        speed_from_dtau=speed,
        launch_speed_from_dtau=launch,
        speed_variants=speed_variants(args),
        allow_truncated=args.allow_truncated,
        **_detector_options(args),
    )
    summary["speed_model"] = speed_desc
    if getattr(args, "ball_mass_err", None) is not None or getattr(args, "ball_radius_err", None):
        summary["speed_model"] += (
            f"; V_err_mps and eps_err include the drag parameters' errors (mass "
            f"+-{args.ball_mass_err or 0:g} kg, radius +-{args.ball_radius_err or 0:g} m, "
            "first order; common to all impacts)"
        )
    stem = path.stem
    V.check_finite_table(table, what=f"{path}: the impact table")
    with plan:
        write_csv(table, out / f"{stem}.csv", plan=plan, na_rep="", float_format="%.10g")
        if args.plot:
            from acoustics.figures import analysis_figure

            wave = io.read_envelope(path, channel=summary["channel"])
            fig = analysis_figure(table, waveform=wave, title=f"{path.name}: {len(table)} impacts")
            save_figure(fig, out / f"{stem}.png", plan=plan)
        if args.report:
            from acoustics.report import report_html

            write_text(report_html(table, summary, recording=path), out / f"{stem}.html", plan=plan)
        write_json(summary, out / f"{stem}.json", plan=plan)
    return summary


def _write_index(out: Path, paths: list, summaries: list, errors: dict) -> None:
    """``out/index.html``: one line per recording, linking its report (flags from its CSV)."""
    import pandas as pd

    from acoustics.report import write_index

    by_path = {s["path"]: s for s in summaries}
    rows = []
    for path in paths:
        row = {"name": path.name}
        summ = by_path.get(str(path))
        if summ is None:
            row["error"] = errors.get(str(path), "failed")
        else:
            row.update(href=f"{path.stem}.html", summary=summ)
            row["table"] = pd.read_csv(out / f"{path.stem}.csv", dtype={"flag": str})
        rows.append(row)
    write_index(out / "index.html", rows)


# option -> (lo, hi, lo_open, why): physical bounds of the numbers analyse accepts
OPTION_BOUNDS = {
    "g": (0.0, 1e3, True, "m/s^2; Earth has 9.81"),
    "channel": (0, 1023, False, "a channel index from 0"),
    "highpass_Hz": (0.0, None, False, ""),
    "ratio_min": (0.0, None, True, ""),
    "snr_min": (0.0, None, True, ""),
    "min_interval_s": (0.0, None, True, ""),
    "guided_pfa": (0.0, 1.0, True, "a false-alarm probability per window"),
    "n_boot": (2, 10_000, False, "bootstrap replicates per impact; 40 give sigma to ~11 %"),
}


def run(args) -> int:
    if not (args.g > 0 and args.g < 1e3):
        raise ParameterError(f"--g must be a positive acceleration in m/s^2, got {args.g}")
    V.check_options(args, OPTION_BOUNDS)
    paths = [Path(r) for r in args.recordings]
    stems = [p.stem for p in paths]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise ParameterError(
            f"several recordings would write the same output name {dup}; "
            "analyse them into different --out folders"
        )
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out} exists and is not a folder")
    hooks = speed_hooks(args)
    # every output of the batch checked before the first recording is read
    plans = [plan_outputs(p, out, args, paths) for p in paths]
    for plan in plans:
        plan.check()
    from tqdm import tqdm

    from bouncelab.cli import environment_error, one_line

    show = len(paths) > 1 and sys.stderr.isatty()
    summaries, failed, errors = [], [], {}
    bar = tqdm(paths, desc="analyse", unit="file", disable=not show, file=sys.stderr)
    for path, plan in zip(bar, plans, strict=True):
        try:
            summ = _analyse_one(path, out, args, hooks, plan)
        except Exception as exc:
            # bad input or the environment (permission, disk full) fails this file only
            env = environment_error(exc)
            if not isinstance(exc, BounceLabError) and env is None:
                raise
            if len(paths) == 1:
                raise
            failed.append(str(path))
            msg = one_line(exc) if isinstance(exc, BounceLabError) else f"{path}: {env}"
            errors[str(path)] = msg
            print(f"bouncelab analyse: error: {msg}", file=sys.stderr)
            continue
        for note in summ["notes"]:
            print(f"bouncelab analyse: note: {path}: {note}", file=sys.stderr)
        summaries.append(summ)
    if args.report and len(paths) > 1:
        _write_index(out, paths, summaries, errors)
    if args.json:
        from bouncelab.outputs import to_json

        print(to_json(summaries if len(paths) > 1 else summaries[0]))
    if failed:
        print(
            f"bouncelab analyse: {len(failed)} of {len(paths)} recordings failed", file=sys.stderr
        )
        return 1
    return 0
