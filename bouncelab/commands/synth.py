"""`bouncelab synth`: a piezo recording of simulated bounces, with its ground truth.

    bouncelab synth SCENE.toml --out rec.wav [--truth truth.csv] [--seed N]

Simulates the scene's drops (:func:`model.simulate.simulate_scene`), renders what the
sensor(s) under the plate record (:mod:`acoustics.synth`) and writes the recording
(WAV or FLAC as ``[recording] format`` says) and, with ``--truth``, the truth table:
the columns of ``bouncelab analyse`` (sequence, i, tau_s, dtau_s, V_mps, eps) from the
true arrival times, plus t_impact_s, x_m, y_m, eps_true, V_true_mps, ... Both files are
written atomically. The same scene and seed give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bouncelab.errors import ParameterError

_SUFFIX = {".wav": "WAV", ".flac": "FLAC"}


def register(sub):
    p = sub.add_parser(
        "synth",
        help="synthesise a piezo recording of a scene, with ground truth",
        description="Simulate the drops of SCENE.toml and render the piezo recording "
        "([plate], [recording], [noise], [drops] sections) with its truth table.",
    )
    p.add_argument("scene", metavar="SCENE.toml", help="scene file")
    p.add_argument(
        "--out",
        required=True,
        metavar="REC.wav",
        help="recording to write (.wav or .flac, matching [recording] format)",
    )
    p.add_argument("--truth", metavar="TRUTH.csv", help="write the truth table here")
    p.add_argument(
        "--seed", type=int, default=0, help="random seed of simulation and noise (default 0)"
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from acoustics.synth import synthesise_scene
    from bouncelab.scene import load_scene

    scene = load_scene(args.scene)
    out = Path(args.out)
    fmt = scene.get("recording", {}).get("format", "WAV")
    if _SUFFIX.get(out.suffix.lower()) != fmt:
        raise ParameterError(
            f"--out {out}: the file name must end in "
            f"{'.wav' if fmt == 'WAV' else '.flac'} for [recording] format = "
            f"{fmt}"
        )
    if args.seed < 0:
        raise ParameterError(f"--seed must be >= 0, got {args.seed}")
    s = synthesise_scene(
        scene, rng=np.random.default_rng(args.seed), out_path=out, truth_path=args.truth
    )
    print(
        f"wrote {s['out']}: {s['duration_s']:.2f} s, {s['fs_Hz']} Hz, {s['channels']} "
        f"channel(s), {s['n_drops']} drop(s), {s['n_impacts']} impacts, peak "
        f"{s['peak']:.3g} FS, {s['n_modes']} modes, c = {s['wave_speed_mps']:.1f} m/s"
        + (f"; truth in {s['truth']}" if s["truth"] else "")
    )
    for note in s["notes"]:
        print(f"note: {note}")
    return 0
