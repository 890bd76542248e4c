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

Drag-corrected speeds: :func:`add_speed_options` adds
``--ball-mass KG --ball-radius M [--air-density] [--air-viscosity] [--drag-coefficient]
[--ball-mass-err] [--ball-radius-err]`` to the parser and :func:`speed_model` turns them
into an :class:`acoustics.speed.SpeedModel` (checked, messages naming the options), whose
callables :func:`acoustics.sequence.impact_table` uses for ``V_mps`` and ``eps``; the
summary records ``speed_model``. The Python API is :func:`bouncelab.analyse`.
"""

from __future__ import annotations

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


def speed_model(args):
    """The :class:`acoustics.speed.SpeedModel` of the parsed options, checked."""
    from acoustics.speed import SpeedModel

    model = SpeedModel(
        ball_mass_kg=getattr(args, "ball_mass", None),
        ball_radius_m=getattr(args, "ball_radius", None),
        air_density_kgpm3=getattr(args, "air_density", None),
        air_viscosity_Pas=getattr(args, "air_viscosity", None),
        drag_coefficient=getattr(args, "drag_coefficient", None),
        ball_mass_err_kg=getattr(args, "ball_mass_err", None),
        ball_radius_err_m=getattr(args, "ball_radius_err", None),
    )
    model.check(g_mps2=args.g)
    return model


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
        "--faint-onset-error",
        action="store_true",
        help="add the guided (faint) picks' measured onset error to their tau_err_s "
        "(off by default: calibrated on the stress set only, over-states real recordings)",
    )
    d.add_argument(
        "--faint-repick-error",
        action="store_true",
        help="add the guided (faint) picks' re-picks from scratch on copies with the local "
        "background added to their tau_err_s (off by default: not yet calibrated everywhere)",
    )
    d.add_argument(
        "--precursor-error",
        action="store_true",
        help="add the AIC change point's disagreement where a precursor precedes the "
        "fitted onset (off by default: over-states eps on modal fields and real recordings)",
    )
    d.add_argument(
        "--lobe-error",
        action="store_true",
        help="add the lobe-choice term to the first pass's tau_err_s (the pick re-made with "
        "its window half a fit window earlier; off by default: sample scenes not improved)",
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
        help="lower the high-pass for impacts not heard above it, chosen on the first 30 s "
        "(the default)",
    )
    d.add_argument(
        "--fixed-highpass",
        action="store_false",
        dest="adaptive_highpass",
        default=None,
        help="keep the high-pass at --highpass-Hz whatever the recording",
    )
    d.add_argument(
        "--double-contacts",
        action="store_true",
        dest="double_contacts",
        default=None,
        help="test every impact for a second contact 0.4-3.2 ms after it (columns double, "
        "double_gap_s; analyse takes ~1.6x as long)",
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
        "double_contacts",
    ):
        v = getattr(args, name, None)
        if v is not None:
            opts[name] = v
    return opts


def _error_options(args) -> dict:
    """Options of the timing-error stage (acoustics/uncertainty.py), as the API builds them."""
    from bouncelab._api.analyse import TimingErrors

    return TimingErrors(
        error_method=args.error_method,
        n_boot=args.n_boot,
        faint_onset_error=args.faint_onset_error,
        faint_repick_error=args.faint_repick_error,
        precursor_error=args.precursor_error,
        lobe_error=args.lobe_error,
    ).options()


def _settings(args):
    """The analysis of each recording as plain data (:class:`bouncelab.archive.ArchiveSettings`)."""
    from acoustics.onset import settings_from_options
    from bouncelab.archive import ArchiveSettings

    speed = speed_model(args)
    det = _detector_options(args)
    settings_from_options(**det)  # bad detector options: one error before any file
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
        options=options,
        drag=speed.drag_kwargs(),
        drag_err=speed.error_kwargs(),
        plot=args.plot,
        report=args.report,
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
    settings = _settings(args)  # checks the detector and drag options
    single = len(inputs) == 1

    def report(key, rec):
        if rec["status"] == "rendered":  # done before: only its PNG/HTML written now
            if single:
                print(
                    f"bouncelab analyse: {rec['summary']['path']}: done before with these "
                    f"settings; wrote {', '.join(rec['outputs'])} from the stored results "
                    "(not analysed again)",
                    file=sys.stderr,
                )
            return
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
    if res.get("n_rendered"):
        head += (
            f" of which {res['n_rendered']} given their --report/--plot outputs from the stored "
            "results (not analysed again)"
        )
    if xrt:
        head += (
            f"; {res['n_impacts']} impacts in {res['audio_s'] / 3600:.3f} h of audio in "
            f"{res['elapsed_s']:.1f} s ({xrt:.0f}x real time, {res['jobs']} jobs)"
        )
    if res["table"] is None:  # nothing done into a new folder: none was left
        return head + "; no output folder written"
    return head + f"; table {res['table']} ({res['n_table_impacts']} impacts)"
