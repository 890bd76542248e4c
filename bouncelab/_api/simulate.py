"""``bouncelab.simulate``: event-driven bouncing of the particle a scene describes."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd

from bouncelab._api._common import check_seed, scene_arg
from model.errors import ParameterError

__all__ = ["SimulationResult", "simulate"]


@dataclasses.dataclass
class SimulationResult:
    """The impacts of a scene's simulated drops.

    Attributes
    ----------
    impacts : DataFrame
        One row per impact, the columns of ``bouncelab simulate``
        (:data:`model.simulate.COLUMNS`: ``sequence, i, t_s, V_mps, Vpost_mps, eps, ...``);
        ``impacts.attrs`` holds the contact law and how each drop ended.
    scene : dict
        The validated scene.
    seed : int
    """

    impacts: pd.DataFrame
    scene: dict
    seed: int

    @property
    def kind(self) -> str:
        """``"sphere"``, ``"rough sphere"`` or ``"dumbbell"``."""
        if "eccentricity" in self.scene:
            return "dumbbell"
        return "rough sphere" if "roughness" in self.scene else "sphere"

    def figures(self) -> dict:
        """The figures of ``bouncelab simulate --plot DIR`` by file name: eps against V
        coloured by frequency (Figs. 5/8), sigma_r(V) of Eq. (10) (Figs. 6/9) and for a
        rough sphere the eps histograms beside the analytic p_eps (Fig. 11)."""
        from model import figures

        df, scene = self.impacts, self.scene
        if "eccentricity" in scene:
            q = scene["eccentricity"]["L_over_R"]
            return {
                "fig8_eps_vs_V.png": figures.fig8_eps_vs_V(df, L_over_R=q),
                "fig9_sigma_r.png": figures.fig9_sigma_r({q: df}),
            }
        figs = {
            "fig5_eps_vs_V.png": figures.fig5_eps_vs_V(df, title=f"ε against V, {self.kind}"),
            "fig6_sigma_r.png": figures.fig6_sigma_r(df, title=f"σ_r(V), {self.kind}"),
        }
        if "roughness" in scene:
            figs["fig11_eps_histograms.png"] = _fig11(df, scene, figures)
        return figs

    def plot(self):
        """eps against V coloured by frequency (Fig. 5, or Fig. 8 for a dumbbell).

        Returns
        -------
        matplotlib.figure.Figure
        """
        return next(iter(self.figures().values()))

    def save(self, path: str | os.PathLike) -> None:
        """Write the CSV of ``bouncelab simulate --out`` (atomically)."""
        from bouncelab.outputs import write_csv
        from model.simulate import COLUMNS

        write_csv(self.impacts[list(COLUMNS)], path)


def _fig11(df, scene, figures):
    """Fig. 11 for a rough sphere: eps histograms beside the analytic p_eps.

    Eq. (27) needs one component Omega_x of the pre-impact spin in axes turned so that
    Omega_x = -Omega_y (seed paper Sec. 3.2); for a simulated spin (Omega_x, Omega_y) in the
    plate's axes that is |Omega_xy| / sqrt(2), given as the column ``Omega_x_eq27_radps``.
    """
    rough, ball = scene["roughness"], scene["ball"]
    radius_m = ball["radius_m"]
    df = df.assign(
        Omega_x_eq27_radps=np.hypot(df["Omega_x_radps"], df["Omega_y_radps"]) / np.sqrt(2.0)
    )
    return figures.fig11_eps_histograms(
        df,
        lam_per_m2=rough["n_asperities"] / (4.0 * np.pi * radius_m**2),
        radius_m=radius_m,
        asperity_radius_m=rough["asperity_radius_m"],
        beta=df["beta"].iloc[0] if "beta" in df and len(df) else figures.BETA_DEFAULT,
        omega_x_column="Omega_x_eq27_radps",
        contact=ball.get("contact", "paper"),
    )


def simulate(scene, *, seed: int = 0, progress=None) -> SimulationResult:
    """Simulate the drops of a sphere, rough sphere or dumbbell on a plate.

    Event-driven bouncing (:func:`model.simulate.simulate_scene`): each impact by the
    Padé COR of the viscoelastic contact (seed paper Eq. (9)), rough-sphere asperities
    (Sec. 3.2) or the dumbbell's two contacts (Sec. 3.3), flights with air drag if the
    scene asks. The same table as ``bouncelab simulate SCENE --out``.

    Parameters
    ----------
    scene : str, Path or dict
        A scene file (TOML) or its sections as a dict (``[ball]``, ``[drop]``; optional
        ``[material]``, ``[roughness]``, ``[eccentricity]``, ``[air]``, ``[wear]``).
    seed : int
        Random seed (drop heights, positions, asperities).
    progress : callable, optional
        ``progress(drops_done, impacts_so_far)``.

    Returns
    -------
    SimulationResult
        ``.impacts`` (DataFrame), ``.figures()``, ``.plot()``, ``.save(path)``.

    Raises
    ------
    SceneError
        A scene that breaks the schema (message naming section and key).
    ParameterError
        A bad seed, or a scene without ``[drop]``.

    See Also
    --------
    bouncelab.synth : the recording of these drops.

    Examples
    --------
    >>> import bouncelab
    >>> scene = {"ball": {"radius_m": 0.003, "mass_kg": 0.0009},
    ...          "drop": {"height_m": 0.1, "count": 2, "v_min_mps": 0.5}}
    >>> res = bouncelab.simulate(scene, seed=1)
    >>> int(res.impacts["sequence"].nunique()), bool((res.impacts["V_mps"] > 0).all())
    (2, True)
    >>> bouncelab.simulate(scene, seed=-1)
    Traceback (most recent call last):
    ...
    model.errors.ParameterError: seed: must be in 0..2**63-1 (a seed is an integer >= 0), got -1
    """
    from bouncelab import validate
    from model.simulate import simulate_scene

    seed = check_seed(seed)
    scene = scene_arg(scene)
    if "drop" not in scene:
        raise ParameterError("scene: [drop] section is missing (height_m, count)")
    validate.check_simulation_size(scene)
    df = simulate_scene(scene, rng=np.random.default_rng(seed), progress=progress)
    return SimulationResult(df, scene, seed)
