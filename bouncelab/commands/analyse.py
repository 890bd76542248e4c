"""`bouncelab analyse`: impact times, impact speeds and the COR of every bounce.

    bouncelab analyse REC [REC ...] --out DIR [--plot] [--channel N] [--method aic|threshold|xcorr]
                      [--g 9.81] [detector options] [--json]

Per recording ``<stem>.csv`` (one row per impact, columns of
:data:`acoustics.pipeline.TABLE_COLUMNS`, empty cells where undefined), ``<stem>.json``
(summary) and with ``--plot`` ``<stem>.png`` (waveform with the impacts, eps against V
with running median and 5 %/95 % quantiles). All files are written atomically; inputs are
only read.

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

import sys
from pathlib import Path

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
        "--drag-coefficient",
        type=float,
        dest="drag_coefficient",
        metavar="CD",
        help="quadratic drag coefficient C_d (default 0.47)",
    )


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
    from model.drag import drag_constants, flight_speed_maps

    kw = {
        "air_density_kgpm3": air["air_density"],
        "viscosity_Pas": air["air_viscosity"],
        "drag_coefficient": air["drag_coefficient"],
    }
    kw = {k: v for k, v in kw.items() if v is not None}
    k1, k2 = drag_constants(mass_kg=mass, radius_m=radius, **kw)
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


def _analyse_one(path: Path, out: Path, args, hooks) -> dict:
    from acoustics import io
    from acoustics.pipeline import analyse_recording
    from bouncelab.outputs import save_figure, write_csv, write_json

    speed, launch, speed_desc = hooks
    table, summary = analyse_recording(
        path,
        channel=args.channel,
        method=args.method,
        g_mps2=args.g,
        split=args.split,
        speed_from_dtau=speed,
        launch_speed_from_dtau=launch,
        allow_truncated=args.allow_truncated,
        **_detector_options(args),
    )
    summary["speed_model"] = speed_desc
    stem = path.stem
    write_csv(table, out / f"{stem}.csv", na_rep="", float_format="%.10g")
    if args.plot:
        from acoustics.figures import analysis_figure

        wave = io.read_envelope(path, channel=summary["channel"])
        fig = analysis_figure(table, waveform=wave, title=f"{path.name}: {len(table)} impacts")
        save_figure(fig, out / f"{stem}.png")
    write_json(summary, out / f"{stem}.json")
    return summary


def run(args) -> int:
    if not (args.g > 0 and args.g < 1e3):
        raise ParameterError(f"--g must be a positive acceleration in m/s^2, got {args.g}")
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
    from tqdm import tqdm

    show = len(paths) > 1 and sys.stderr.isatty()
    summaries, failed = [], []
    for path in tqdm(paths, desc="analyse", unit="file", disable=not show, file=sys.stderr):
        try:
            summ = _analyse_one(path, out, args, hooks)
        except BounceLabError as exc:
            if len(paths) == 1:
                raise
            failed.append(str(path))
            print(f"bouncelab analyse: error: {exc}", file=sys.stderr)
            continue
        for note in summ["notes"]:
            print(f"bouncelab analyse: note: {path}: {note}", file=sys.stderr)
        summaries.append(summ)
    if args.json:
        from bouncelab.outputs import to_json

        print(to_json(summaries if len(paths) > 1 else summaries[0]))
    if failed:
        print(
            f"bouncelab analyse: {len(failed)} of {len(paths)} recordings failed", file=sys.stderr
        )
        return 1
    return 0
