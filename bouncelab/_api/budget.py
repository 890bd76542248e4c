"""``bouncelab.budget``: the error budget of a COR measurement (seed paper Sec. 2.1)."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from bouncelab._api._common import check_seed, scene_arg
from model.errors import ParameterError, SceneError

__all__ = ["BudgetResult", "budget", "scene_with_drops"]

MAX_DROPS = 10_000_000


def scene_with_drops(scene: dict, drops: int | None, *, name: str = "drops") -> dict:
    """``scene`` with ``[drop] count`` (and ``[drops] count``) set to ``drops``."""
    if drops is None:
        return scene
    if not 1 <= drops <= MAX_DROPS:
        raise ParameterError(f"{name}: must be in 1..1e7, got {drops}")
    if "drop" not in scene:
        raise SceneError(f"{name} needs a [drop] section in the scene")
    scene["drop"]["count"] = drops
    if scene.get("drops", {}).get("count") is not None:
        scene["drops"]["count"] = drops
    return scene


@dataclasses.dataclass
class BudgetResult:
    """An error budget: per source (a scene) or the timing part (a recording).

    Attributes
    ----------
    result : dict
        :func:`acoustics.budget.error_budget` (a scene) or
        :func:`acoustics.budget.recording_budget` (a recording).
    kind : {"scene", "recording"}
    title : str
        The report's title.
    table : DataFrame or None
        For a recording, the analysed impacts the budget was made from.
    seconds : dict
        Run times in s (for a recording: ``analyse`` and ``budget``).
    """

    result: dict
    kind: str
    title: str
    table: object = None
    seconds: dict = dataclasses.field(default_factory=dict)

    @property
    def summary(self) -> dict:
        """The JSON object of ``bouncelab budget --json`` (for a recording without the
        ``recording`` and ``seconds`` fields of the command)."""
        from acoustics.budget_report import budget_json, recording_json

        return budget_json(self.result) if self.kind == "scene" else recording_json(self.result)

    def markdown(self, *, title: str | None = None) -> str:
        """The Markdown report of ``bouncelab budget`` (default title :attr:`title`)."""
        from acoustics.budget_report import budget_markdown, recording_markdown

        render = budget_markdown if self.kind == "scene" else recording_markdown
        return render(self.result, title=title or self.title)

    def plot(self, *, title: str | None = None):
        """The figure of ``bouncelab budget --plot``.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from acoustics.figures_budget import budget_figure, recording_budget_figure

        if self.kind == "scene":
            return budget_figure(self.result, title=title)
        return recording_budget_figure(self.table, self.result, title=title)


def budget(
    scene=None,
    *,
    recording: str | os.PathLike | None = None,
    channel: int | None = None,
    seed: int = 0,
    drops: int | None = None,
    sources: list[str] | None = None,
    bins: int | None = None,
    total: bool = True,
    progress=None,
) -> BudgetResult:
    """The error budget of a COR measurement, source by source or of a real recording.

    With ``scene``: the scene is simulated and analysed with one error source at a time
    (timing, location, air_drag, wear, roughness, eccentricity, as declared), then all
    together, and bias, std and relative error of ``1 - eps`` are reported per impact-speed
    bin (:func:`acoustics.budget.error_budget`). With ``recording``: the timing part of
    the recording's scatter estimated from the data, and what is left for the ball
    (:func:`acoustics.budget.recording_budget`). The numbers of ``bouncelab budget``.

    Parameters
    ----------
    scene : str, Path or dict, optional
        A scene file or its sections as a dict.
    recording : str or Path, optional
        A recording (WAV/FLAC/OGG) instead of a scene, or the ``impacts.parquet`` of
        ``bouncelab analyse`` on an archive.
    channel : int, optional
        Channel of ``recording`` (default the most impulsive one).
    seed : int
        Random seed (scene).
    drops : int, optional
        Number of drops to simulate, overriding the scene's.
    sources : list of str, optional
        Subset of the scene's declared sources (default all).
    bins : int, optional
        Number of V bins.
    total : bool
        Also run all sources together (scene).
    progress : callable, optional
        ``progress(part_name)`` after each part (scene).

    Returns
    -------
    BudgetResult
        ``.result``, ``.summary`` (dict), ``.markdown()``, ``.plot()``.

    Raises
    ------
    ParameterError
        Neither or both of ``scene`` and ``recording``, options that apply to the other
        mode, or out of range (the message names the parameter).

    See Also
    --------
    bouncelab.analyse : the analysis a recording's budget starts from.

    Examples
    --------
    The timing budget of a synthesised recording:

    >>> import bouncelab
    >>> scene = {"ball": {"radius_m": 0.003, "mass_kg": 0.0009},
    ...          "drop": {"height_m": 0.05, "count": 1, "v_min_mps": 0.6},
    ...          "plate": {}, "recording": {"sample_rate_Hz": 16000}}
    >>> import tempfile, pathlib
    >>> wav = pathlib.Path(tempfile.mkdtemp()) / "rec.wav"
    >>> bouncelab.synth(scene, seed=2).write(wav)
    >>> b = bouncelab.budget(recording=wav, bins=1)
    >>> b.kind, b.markdown().startswith("## Timing budget of rec.wav")
    ('recording', True)
    >>> bouncelab.budget(scene, recording=wav)
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: give either scene or recording, not both
    """
    seed = check_seed(seed)
    if bins is not None and (isinstance(bins, bool) or not isinstance(bins, (int, np.integer))):
        raise ParameterError(f"bins: the number of V bins must be an integer, got {bins!r}")
    if recording is not None:
        if scene is not None:
            raise ParameterError("give either scene or recording, not both")
        for name, value in (("drops", drops), ("sources", sources)):
            if value is not None:
                raise ParameterError(f"{name} applies to a scene, not to a recording")
        return _recording(Path(recording), channel=channel, bins=bins)
    if scene is None:
        raise ParameterError("give a scene (file or dict) or recording=")
    if channel is not None:
        raise ParameterError("channel applies to a recording, not to a scene")
    from acoustics.budget import error_budget
    from bouncelab import validate

    title_name = Path(scene).name if isinstance(scene, (str, os.PathLike)) else "scene"
    scene = scene_with_drops(scene_arg(scene), drops)
    validate.check_simulation_size(scene, drops_option="drops")
    if sources is not None and not [s for s in sources if s.strip()]:
        raise ParameterError("sources: give at least one source name")
    result = error_budget(
        scene,
        rng=np.random.default_rng(seed),
        sources=sources,
        V_bins=bins,
        total=total,
        progress=progress,
    )
    return BudgetResult(result, "scene", f"Error budget of {title_name} (seed {seed})")


def _recording(path: Path, *, channel, bins) -> BudgetResult:
    from acoustics.pipeline import analyse_recording
    from acoustics.recording_budget import recording_budget

    t0 = time.perf_counter()
    if path.suffix.lower() == ".parquet":  # the table of `bouncelab analyse` on an archive
        from bouncelab.archive import drops_table

        if channel is not None:
            raise ParameterError("channel applies to a recording, not to impacts.parquet")
        table = drops_table(path)
    else:
        table, _summary = analyse_recording(path, channel=channel)
    t1 = time.perf_counter()
    rb = recording_budget(table, **({"V_bins": bins} if bins else {}))
    seconds = {"analyse": t1 - t0, "budget": time.perf_counter() - t1}
    return BudgetResult(rb, "recording", f"Timing budget of {path.name}", table, seconds)
