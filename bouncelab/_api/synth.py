"""``bouncelab.synth``: the piezo recording of a scene's simulated drops, with its truth."""

from __future__ import annotations

import dataclasses
import io
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from bouncelab._api._common import check_seed, out_path, scene_arg
from model.errors import ParameterError, ResourceError

__all__ = ["SynthResult", "recording_size", "synth"]

SUFFIX = {"WAV": ".wav", "FLAC": ".flac"}
_BYTES = {"PCM_16": 2, "PCM_24": 3, "PCM_32": 4, "FLOAT": 4}  # per sample and channel
WAV_MAX_BYTES = 2**32 - 1  # RIFF sizes are 32-bit: a WAV holds at most 4 GiB
MAX_DURATION_S = 24 * 3600.0  # a day of recording: longer is a mistake in [drops] or pause_s


def recording_size(impacts: pd.DataFrame, scene: dict) -> tuple[float, float]:
    """``(duration_s, bytes)`` of the recording of ``impacts``, refused if too large.

    Raises
    ------
    ResourceError
        Longer than a day, or a WAV beyond 4 GiB.
    """
    from acoustics.synth import check_measurement_scene
    from bouncelab.outputs import _human

    setup = check_measurement_scene(scene)
    dr = setup.drops
    span = impacts.groupby("sequence")["t_s"].max().to_numpy() if len(impacts) else np.zeros(0)
    pauses = dr["pause_s"] * max(len(span) - 1, 0)
    duration = dr["lead_in_s"] + float(np.sum(span)) + pauses + dr["tail_s"] + 0.01
    nbytes = duration * setup.fs_Hz * setup.n_channels * _BYTES[setup.subtype]
    if duration > MAX_DURATION_S:
        raise ResourceError(
            f"the recording would last {duration / 3600:.3g} h (limit {MAX_DURATION_S / 3600:g} h, "
            "a mistake in [drops] count, pause_s or [drop] count?)"
        )
    if setup.format == "WAV" and nbytes > WAV_MAX_BYTES:
        raise ResourceError(
            f"the recording would be ~{_human(nbytes)}, more than a WAV file can hold "
            '(4 GiB); use [recording] format = "FLAC" or fewer drops'
        )
    return duration, nbytes


@dataclasses.dataclass
class SynthResult:
    """A synthesised recording, as its file holds it, and its ground truth.

    Attributes
    ----------
    samples : ndarray, shape (n, channels)
        The recording in full-scale units, read back from the encoded file (so quantised
        as ``[recording] subtype`` says: exactly what an analysis of the file sees).
    fs_Hz : int
        Sample rate in Hz.
    truth : DataFrame
        The truth table of ``bouncelab synth --truth``: the columns of ``bouncelab
        analyse`` (``sequence, i, tau_s, dtau_s, V_mps, eps``) from the true arrival
        times, plus ``t_impact_s, x_m, y_m, eps_true, V_true_mps, clipped, ...``.
    summary : dict
        Duration, channels, drops, impacts, peak, modes, wave speed, notes.
    format : {"WAV", "FLAC"}
    """

    samples: np.ndarray
    fs_Hz: int
    truth: pd.DataFrame
    summary: dict
    format: str
    _file: bytes = dataclasses.field(repr=False, default=b"")
    _truth_csv: str = dataclasses.field(repr=False, default="")

    def write(self, path: str | os.PathLike, *, truth: str | os.PathLike | None = None) -> None:
        """Write the recording (and the truth CSV) byte for byte as ``bouncelab synth``.

        Raises
        ------
        ParameterError
            A file name whose suffix does not match :attr:`format`.
        """
        from bouncelab.outputs import atomic_path

        path = out_path(path, name="path")
        if path.suffix.lower() != SUFFIX[self.format]:
            raise ParameterError(
                f"path {path}: the file name must end in {SUFFIX[self.format]} for "
                f"[recording] format = {self.format}"
            )
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(self._file)
        if truth is not None:
            with atomic_path(out_path(truth, name="truth")) as tmp:
                Path(tmp).write_text(self._truth_csv)


def synth(scene, *, seed: int = 0) -> SynthResult:
    """Synthesise the piezo recording of a scene's drops, with its ground truth.

    Simulates the drops (:func:`model.simulate.simulate_scene`), renders what the
    sensors under the plate record (plate modes, arrival delays, noise,
    :mod:`acoustics.synth`) and encodes it as ``[recording]`` says. The same scene and
    seed give the same bytes as ``bouncelab synth SCENE --out REC --seed SEED``.

    Parameters
    ----------
    scene : str, Path or dict
        A scene file (TOML) or its sections as a dict (``[ball]``, ``[drop]``,
        ``[plate]``, ``[recording]``; optional ``[noise]``, ``[drops]``, ...).
    seed : int
        Random seed of the simulation and of the noise.

    Returns
    -------
    SynthResult
        ``.samples`` (ndarray, shape (n, channels)), ``.fs_Hz``, ``.truth`` (DataFrame),
        ``.write(path, truth=...)``.

    Raises
    ------
    SceneError
        A scene that breaks the schema.
    ParameterError
        A bad seed.
    ResourceError
        A recording longer than a day or a WAV beyond 4 GiB.

    See Also
    --------
    bouncelab.analyse : measure the recording; compare with ``.truth``.
    bouncelab.simulate : the drops alone.

    Examples
    --------
    >>> import bouncelab
    >>> scene = {"ball": {"radius_m": 0.003, "mass_kg": 0.0009},
    ...          "drop": {"height_m": 0.05, "count": 1, "v_min_mps": 0.6},
    ...          "plate": {}, "recording": {"sample_rate_Hz": 16000}}
    >>> rec = bouncelab.synth(scene, seed=2)
    >>> rec.fs_Hz, rec.samples.shape[1], len(rec.truth) == rec.summary["n_impacts"]
    (16000, 1, True)
    >>> res = bouncelab.analyse(rec.samples, fs_Hz=rec.fs_Hz)
    >>> len(res.impacts) == len(rec.truth)
    True
    """
    import soundfile as sf

    from acoustics.synth import check_measurement_scene, simulation_scene, synthesise_scene
    from bouncelab import validate
    from model.simulate import simulate_scene

    seed = check_seed(seed)
    scene = scene_arg(scene)
    setup = check_measurement_scene(scene)
    sim = simulation_scene(scene)
    validate.check_simulation_size(sim)
    rng = np.random.default_rng(seed)
    impacts = simulate_scene(sim, rng=rng)  # the stream synthesise_scene would draw
    recording_size(impacts, scene)
    with tempfile.TemporaryDirectory(prefix="bouncelab-synth-") as tmp:
        rec = Path(tmp) / f"rec{SUFFIX[setup.format]}"
        truth_path = Path(tmp) / "truth.csv"
        summary = synthesise_scene(
            scene, rng=rng, out_path=rec, truth_path=truth_path, impacts=impacts
        )
        data = rec.read_bytes()
        truth_csv = truth_path.read_text()
    samples, fs = sf.read(io.BytesIO(data), dtype="float64", always_2d=True)
    summary = {k: v for k, v in summary.items() if k not in ("out", "truth")}
    truth = pd.read_csv(io.StringIO(truth_csv))
    return SynthResult(samples, int(fs), truth, summary, setup.format, data, truth_csv)
