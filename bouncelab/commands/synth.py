"""`bouncelab synth`: a piezo recording of simulated bounces, with its ground truth.

    bouncelab synth SCENE.toml --out rec.wav [--truth truth.csv] [--seed N]

Simulates the scene's drops (:func:`model.simulate.simulate_scene`), renders what the
sensor(s) under the plate record (:mod:`acoustics.synth`) and writes the recording
(WAV or FLAC as ``[recording] format`` says) and, with ``--truth``, the truth table:
the columns of ``bouncelab analyse`` (sequence, i, tau_s, dtau_s, V_mps, eps) from the
true arrival times, plus t_impact_s, x_m, y_m, eps_true, V_true_mps, ... Both files are
written atomically. The same scene and seed give the same bytes (as
:func:`bouncelab.synth`, which holds the recording in memory; this command streams it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bouncelab import validate as V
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
    from acoustics.synth import simulation_scene, synthesise_scene
    from bouncelab._api.synth import recording_size
    from bouncelab.outputs import OutputPlan
    from bouncelab.scene import load_scene
    from model.simulate import simulate_scene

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
    plan = OutputPlan(inputs=[args.scene])
    plan.add(out, option="--out", formats=("wav", "flac"))
    truth = plan.add(args.truth, option="--truth")
    plan.check()
    sim = simulation_scene(scene)
    V.check_simulation_size(sim)
    rng = np.random.default_rng(args.seed)
    impacts = simulate_scene(sim, rng=rng)  # the stream synthesise_scene would draw
    _duration, nbytes = recording_size(impacts, scene)  # refused if too large
    plan.spec(out)["size"] = int(nbytes)
    plan.check()  # free disk for the estimated size
    with plan:
        s = synthesise_scene(
            scene,
            rng=rng,
            out_path=plan.tmp(out),
            truth_path=None if truth is None else plan.tmp(truth),
            impacts=impacts,
        )
    s["out"], s["truth"] = str(out), None if truth is None else str(truth)
    print(
        f"wrote {s['out']}: {s['duration_s']:.2f} s, {s['fs_Hz']} Hz, {s['channels']} "
        f"channel(s), {s['n_drops']} drop(s), {s['n_impacts']} impacts, peak "
        f"{s['peak']:.3g} FS, {s['n_modes']} modes, c = {s['wave_speed_mps']:.1f} m/s"
        + (f"; truth in {s['truth']}" if s["truth"] else "")
    )
    for note in s["notes"]:
        print(f"note: {note}")
    return 0
