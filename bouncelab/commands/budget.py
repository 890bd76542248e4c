"""`bouncelab budget`: the error budget of a COR measurement (seed paper Sec. 2.1).

Two modes:

* ``bouncelab budget SCENE.toml``: simulate and analyse the scene with one error source
  at a time, then all together (:func:`acoustics.budget.error_budget`);
* ``bouncelab budget --recording REC``: the timing part of a real recording estimated
  from the data, and what is left for the ball (:func:`acoustics.budget.recording_budget`).

The Markdown report goes to stdout (and to ``--report``), ``--json`` prints one JSON
object instead, ``--plot DIR`` writes the figure.
"""

from __future__ import annotations

import sys
from pathlib import Path

from bouncelab import validate as V
from bouncelab.errors import ParameterError


def register(sub):
    p = sub.add_parser(
        "budget",
        help="error budget of a COR measurement: per error source, or of a real recording",
        description="Simulate SCENE.toml with one error source at a time (timing, location, "
        "air_drag, wear, roughness, eccentricity) and all together, and report "
        "bias, std and relative error of 1-eps per impact-speed bin; or, with "
        "--recording, estimate the timing part of a real recording's scatter.",
    )
    p.add_argument("scene", nargs="?", metavar="SCENE.toml", help="scene file")
    p.add_argument(
        "--recording",
        metavar="REC",
        help="budget of a real recording instead (or of impacts.parquet of an archive)",
    )
    p.add_argument(
        "--channel",
        type=int,
        default=None,
        help="channel of --recording (default: the most impulsive one)",
    )
    p.add_argument("--report", metavar="FILE.md", help="also write the Markdown report here")
    p.add_argument("--plot", metavar="DIR", help="write the figure (PNG) into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of Markdown")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--drops", type=int, default=None, help="number of drops to simulate (overrides the scene)"
    )
    p.add_argument(
        "--sources",
        default=None,
        help="comma-separated subset of the declared sources (default: all)",
    )
    p.add_argument("--bins", type=int, default=None, help="number of V bins")
    p.add_argument("--no-total", action="store_true", help="skip the all-sources-together run")
    p.set_defaults(func=run)


def _plan(args, inputs, plot_name):
    """The run's outputs (``--report``, ``--plot DIR/<stem>_budget.png``), checked now."""
    from bouncelab.outputs import OutputPlan

    plan = OutputPlan(inputs=inputs)
    plan.add(args.report, option="--report")
    if args.plot:
        plan.add(Path(args.plot) / plot_name, option="--plot", formats="plot")
    return plan.check()


def _emit(args, markdown: str, obj: dict, plan, fig=None, plot_path=None) -> None:
    from bouncelab.outputs import save_figure, to_json, write_text

    with plan:
        if fig is not None:
            save_figure(fig, plot_path, plan=plan)
        if args.report:
            write_text(markdown, args.report, plan=plan)
    if args.json:
        print(to_json(obj))
    else:
        print(markdown, end="")


def _run_recording(args) -> int:
    path = Path(args.recording)
    if args.scene is not None:
        raise ParameterError("give either SCENE.toml or --recording REC, not both")
    for opt in ("drops", "sources"):
        if getattr(args, opt) is not None:
            raise ParameterError(f"--{opt} applies to a scene, not to --recording")

    from bouncelab._api.budget import budget

    plot_path = Path(args.plot) / f"{path.stem}_budget.png" if args.plot else None
    plan = _plan(args, [path], f"{path.stem}_budget.png")
    if path.suffix.lower() == ".parquet" and args.channel is not None:
        raise ParameterError("--channel applies to a recording, not to impacts.parquet")
    res = budget(recording=path, channel=args.channel, bins=args.bins)
    t = res.seconds
    md = res.markdown()
    md += f"\nRun time: analyse {t['analyse']:.2f} s, budget {t['budget']:.3f} s.\n"
    obj = res.summary
    obj["recording"] = str(path)
    obj["seconds"] = t
    fig = res.plot(title=path.name) if args.plot else None
    _emit(args, md, obj, plan, fig, plot_path)
    return 0


def run(args) -> int:
    if args.seed < 0:
        raise ParameterError(f"--seed: must be >= 0, got {args.seed}")
    if args.recording is not None:
        return _run_recording(args)
    if args.scene is None:
        raise ParameterError("give a scene file (bouncelab budget SCENE.toml) or --recording REC")
    if args.channel is not None:
        raise ParameterError("--channel applies to --recording, not to a scene")

    from tqdm import tqdm

    from acoustics.budget import declared_sources
    from bouncelab._api.budget import budget, scene_with_drops
    from bouncelab.scene import load_scene

    scene_path = Path(args.scene)
    plot_path = Path(args.plot) / f"{scene_path.stem}_budget.png" if args.plot else None
    plan = _plan(args, [scene_path], f"{scene_path.stem}_budget.png")
    scene = scene_with_drops(load_scene(scene_path), args.drops, name="--drops")
    V.check_simulation_size(scene, drops_option="--drops")
    sources = None
    if args.sources is not None:
        sources = [s.strip() for s in args.sources.split(",") if s.strip()]
        if not sources:
            raise ParameterError("--sources: give at least one source name")
    n_parts = len(sources if sources is not None else declared_sources(scene))
    n_parts += 0 if args.no_total else 1
    with tqdm(total=n_parts, desc="budget", unit="part", file=sys.stderr, disable=None) as bar:

        def progress(name):
            bar.set_postfix_str(name)
            bar.update(1)

        res = budget(
            scene,
            seed=args.seed,
            sources=sources,
            bins=args.bins,
            total=not args.no_total,
            progress=progress,
        )
    md = res.markdown(title=f"Error budget of {scene_path.name} (seed {args.seed})")
    fig = res.plot(title=scene_path.name) if args.plot else None
    _emit(args, md, res.summary, plan, fig, plot_path)
    return 0
