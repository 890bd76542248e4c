"""`bouncelab analyse`: impact times, impact speeds and the COR of every bounce.

    bouncelab analyse DIR|GLOB|FILE ... --out DIR [--jobs N] [--scheduler ADDRESS] [--plot]
                      [--report] [--channel N] [--method aic|threshold|xcorr] [--g 9.81]
                      [detector options] [--error-method shift|bootstrap] [--json]

Per recording ``<stem>.csv`` (one row per impact, columns of
:data:`acoustics.pipeline.TABLE_COLUMNS`, empty cells where undefined), ``<stem>.json``
(summary) and with ``--plot`` ``<stem>.png`` (waveform with the impacts, eps against V
with running median and 5 %/95 % quantiles); with ``--report`` ``<stem>.html`` (every pick,
:mod:`acoustics.report`) and for several recordings ``index.html``. All files are written
atomically (each recording's together, after every output of the run was checked); inputs
are only read. Batches (:mod:`bouncelab.archive`) run in parallel (``--jobs``, or a Dask
cluster with ``--scheduler``), resume after an interruption (``manifest.sqlite``) and end
with one table of all recordings, ``impacts.parquet``.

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
from model.constants import G_MPS2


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


def check_drag_errors(args) -> None:
    """Check ``--ball-mass-err`` / ``--ball-radius-err``: each needs the drag model, is
    >= 0, and the ball moved by it must pass :func:`speed_hooks`' checks too. The models
    with the parameters at +1 sigma are built by :mod:`bouncelab.archive` (``_hooks``).
    """
    errs = {k: getattr(args, f"ball_{k}_err", None) for k in ("mass", "radius")}
    if all(v is None for v in errs.values()):
        return
    if getattr(args, "ball_mass", None) is None or getattr(args, "ball_radius", None) is None:
        raise ParameterError("--ball-mass-err/--ball-radius-err need --ball-mass and --ball-radius")
    for k, e in errs.items():
        if e is None:
            continue
        if not (math.isfinite(e) and e >= 0):
            raise ParameterError(f"--ball-{k}-err must be >= 0, got {e!r}")
        moved = argparse.Namespace(**vars(args))
        setattr(moved, f"ball_{k}", getattr(args, f"ball_{k}") + e)
        speed_hooks(moved)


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
    from bouncelab.archive import speed_maps
    from model.drag import check_ball_density

    kw = {
        "air_density_kgpm3": air["air_density"],
        "viscosity_Pas": air["air_viscosity"],
        "drag_coefficient": air["drag_coefficient"],
    }
    hooks = speed_maps(mass_kg=mass, radius_m=radius, g_mps2=args.g, **kw)
    try:
        check_ball_density(mass_kg=mass, radius_m=radius)
    except ParameterError as exc:
        raise ParameterError(f"--ball-mass {mass:g} --ball-radius {radius:g}: {exc}") from None
    return hooks


def register(sub):
    p = sub.add_parser(
        "analyse",
        help="impact times, speeds and COR of every bounce in recordings",
        description="Detect the impacts in each recording (WAV/FLAC/OGG), split them into "
        "drop sequences and compute V_i = (g/2) dtau_i and "
        "eps_i = dtau_{i+1}/dtau_i with their uncertainties (seed paper Eq. (2)).",
    )
    p.add_argument(
        "recordings",
        nargs="+",
        metavar="DIR|GLOB|FILE",
        help="recordings: files, folders (searched recursively) or glob patterns ('**/*.wav')",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output folder (per recording CSV/JSON, manifest.sqlite, impacts.parquet)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes (default: all cores of this machine)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask cluster (tcp://host:8786; needs bouncelab[dask] and the files "
        "on storage the workers share)",
    )
    p.add_argument(
        "--split-s",
        type=float,
        default=1800.0,
        dest="split_s",
        metavar="S",
        help="recordings longer than S seconds are analysed in segments by several workers "
        "(same result; default 1800)",
    )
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
        default=G_MPS2,
        metavar="MPS2",
        help=f"gravitational acceleration in m/s^2 (default {G_MPS2})",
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
    return opts


def _error_options(args) -> dict:
    """Options of the timing-error stage (acoustics/uncertainty.py)."""
    return {
        "error_method": getattr(args, "error_method", "shift"),
        "n_boot": getattr(args, "n_boot", 40),
    }


def _settings(args):
    """The analysis of each recording as plain data (:class:`bouncelab.archive.ArchiveSettings`)."""
    from acoustics.onset import settings_from_options
    from bouncelab.archive import ArchiveSettings

    det = _detector_options(args)
    settings_from_options(**det)  # bad detector options: one error before any file
    drag = drag_err = None
    if getattr(args, "ball_mass", None) is not None:
        drag = {
            "mass_kg": args.ball_mass,
            "radius_m": args.ball_radius,
            "air_density_kgpm3": args.air_density,
            "viscosity_Pas": args.air_viscosity,
            "drag_coefficient": args.drag_coefficient,
        }
        errs = {"mass_kg": args.ball_mass_err, "radius_m": args.ball_radius_err}
        drag_err = {k: v for k, v in errs.items() if v is not None} or None
    options = {
        "channel": args.channel,
        "method": args.method,
        "g_mps2": args.g,
        "split": args.split,
        "allow_truncated": args.allow_truncated,
        **det,
        **_error_options(args),
    }
    return ArchiveSettings(
        options=options, drag=drag, drag_err=drag_err, plot=args.plot, report=args.report
    )


# option -> (lo, hi, lo_open, why): physical bounds of the numbers analyse accepts
OPTION_BOUNDS = {
    "g": (0.0, 1e3, True, f"m/s^2; Earth has {G_MPS2}"),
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
    if args.jobs is not None and args.jobs < 1:
        raise ParameterError(f"--jobs must be >= 1, got {args.jobs}")
    if not args.split_s > 0:
        raise ParameterError(f"--split-s must be > 0 s, got {args.split_s}")
    from bouncelab.archive import analyse_archive, expand_inputs

    inputs = expand_inputs(args.recordings)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out} exists and is not a folder")
    speed_hooks(args)  # checks the drag options
    check_drag_errors(args)  # and their errors
    settings = _settings(args)
    single = len(inputs) == 1

    def report(key, rec):
        if rec["status"] != "done":
            if not single:
                print(f"bouncelab analyse: error: {one_line(rec['error'])}", file=sys.stderr)
            return
        for note in rec["summary"]["notes"]:
            print(f"bouncelab analyse: note: {rec['summary']['path']}: {note}", file=sys.stderr)

    from bouncelab.cli import one_line

    # every output of the run is checked (bouncelab.archive.check_outputs) before the first
    # recording is read; each recording's outputs are moved into place together
    res = analyse_archive(
        inputs,
        out=out,
        settings=settings,
        jobs=args.jobs,
        scheduler=args.scheduler,
        split_s=args.split_s,
        progress=not single and sys.stderr.isatty(),
        on_result=report,
    )
    if single and res["failed"]:
        raise BounceLabError(res["failed"][0][1])
    if args.json:
        from bouncelab.outputs import to_json

        summaries = res["summaries"]
        print(to_json(summaries if not single else (summaries or [None])[0]))
    if not single:
        print(_summary_line(res), file=sys.stderr)
    if res["failed"]:
        print(
            f"bouncelab analyse: {len(res['failed'])} of {len(inputs)} recordings failed",
            file=sys.stderr,
        )
        return 1
    return 0


def _summary_line(res: dict) -> str:
    xrt = res["x_real_time"]
    head = (
        f"bouncelab analyse: {res['n_files']} files: {res['n_done']} ok, {res['n_failed']} "
        f"failed, {res['n_skipped']} skipped (done before)"
    )
    if xrt:
        head += (
            f"; {res['n_impacts']} impacts in {res['audio_s'] / 3600:.3f} h of audio in "
            f"{res['elapsed_s']:.1f} s ({xrt:.0f}x real time, {res['jobs']} jobs)"
        )
    if res["table"] is None:  # nothing done into a new folder: none was left
        return head + "; no output folder written"
    return head + f"; table {res['table']} ({res['n_table_impacts']} impacts)"
