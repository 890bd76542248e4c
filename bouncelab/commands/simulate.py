"""`bouncelab simulate`: event-driven bouncing of the particle a scene describes.

    bouncelab simulate SCENE.toml --out impacts.csv [--seed N] [--plot DIR]

Writes one CSV row per impact (columns of :func:`model.simulate.simulate_scene`),
atomically. ``--plot DIR`` also writes the figures for the particle type: eps against
V coloured by frequency (Figs. 5/8) and sigma_r(V) of Eq. (10) (Figs. 6/9). A progress
line and a summary go to stderr.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from bouncelab import validate as V
from bouncelab.errors import ParameterError


def register(sub):
    p = sub.add_parser(
        "simulate",
        help="simulate drops of a sphere, rough sphere or dumbbell (CSV of impacts)",
        description="Simulate the drops of SCENE.toml ([ball], [drop]; optional [material], "
        "[roughness], [eccentricity], [air], [wear]) and write one row per impact.",
    )
    p.add_argument("scene", metavar="SCENE.toml", help="scene file")
    p.add_argument("--out", required=True, metavar="IMPACTS.csv", help="CSV file to write")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--plot", metavar="DIR", help="also write the figures (PNG) into DIR")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=run)


def _progress(total, quiet):
    start = time.monotonic()
    last = [0.0]

    def report(done, impacts):
        now = time.monotonic()
        if quiet or (now - last[0] < 0.5 and done < total):
            return
        last[0] = now
        print(
            f"\rsimulate: {done}/{total} drops, {impacts} impacts, {now - start:.1f} s",
            end="" if done < total else "\n",
            file=sys.stderr,
            flush=True,
        )

    return report


def run(args) -> int:
    from bouncelab._api.simulate import simulate
    from bouncelab.outputs import OutputPlan, write_csv
    from bouncelab.scene import load_scene
    from model.simulate import COLUMNS

    V.check_options(args, V.SEED_BOUNDS)
    scene = load_scene(args.scene)
    if "drop" not in scene:
        raise ParameterError(f"{args.scene}: [drop] section is missing (height_m, count)")
    plan = OutputPlan(inputs=[args.scene])
    out = plan.add(args.out, option="--out")
    plot_names = _plot_names(scene) if args.plot else []
    for name in plot_names:
        plan.add(Path(args.plot) / name, option="--plot", formats="plot")
    plan.check()
    t0 = time.monotonic()
    result = simulate(scene, seed=args.seed, progress=_progress(scene["drop"]["count"], args.quiet))
    df = result.impacts
    elapsed = time.monotonic() - t0
    V.check_finite_table(df[list(COLUMNS)], what="the simulated impact table")
    with plan:
        write_csv(df[list(COLUMNS)], out, plan=plan)
        if args.plot:
            paths = write_plots(result, Path(args.plot), plan=plan)
    kind = result.kind
    eps = df["eps"].to_numpy()
    fin = np.isfinite(eps)
    print(
        f"wrote {args.out}: {len(df)} impacts of {df['sequence'].nunique()} drops of a {kind} "
        f"in {elapsed:.2f} s ({len(df) / max(elapsed, 1e-9):.3g} impacts/s); eps mean "
        f"{np.mean(eps[fin]) if fin.any() else float('nan'):.5f}, "
        f"{np.mean(eps[fin] < 0) * 100 if fin.any() else 0:.2f} % negative",
        file=sys.stderr,
    )
    dT = df["dT_J"].to_numpy()
    if len(dT):
        print(
            f"contact law {df.attrs['contact']}: kinetic energy change per impact (J) "
            f"min {dT.min():.3g}, max {dT.max():.3g}; {int(np.sum(dT > 0))} impacts gained energy",
            file=sys.stderr,
        )
    status = df.attrs.get("drop_status")
    if status:
        counts = {k: status.count(k) for k in sorted(set(status))}
        print(
            "drops ended by: " + ", ".join(f"{k} {v}" for k, v in counts.items()), file=sys.stderr
        )
    if args.plot:
        for path in paths:
            print(f"wrote {path}", file=sys.stderr)
    return 0


def _plot_names(scene) -> list[str]:
    if "eccentricity" in scene:
        return ["fig8_eps_vs_V.png", "fig9_sigma_r.png"]
    names = ["fig5_eps_vs_V.png", "fig6_sigma_r.png"]
    return names + (["fig11_eps_histograms.png"] if "roughness" in scene else [])


def write_plots(result, outdir: Path, *, plan=None):
    """Write the figures of a :class:`bouncelab.SimulationResult` into ``outdir``; returns
    the paths. With ``plan`` (a :class:`bouncelab.outputs.OutputPlan` holding them) the
    figures go to its temporaries and appear with the plan's other outputs.
    """
    from bouncelab.outputs import save_figure

    if plan is None:
        outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in result.figures().items():
        path = outdir / name
        save_figure(fig, path, plan=plan)
        paths.append(path)
    return paths
