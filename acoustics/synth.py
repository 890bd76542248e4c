"""Synthesis of piezo recordings of bouncing balls, with ground truth.

A table of impacts (one row per impact: drop ``sequence``, impact number ``i``, time
since release ``t_s``, position ``x_m, y_m`` relative to the release point, pre- and
post-impact normal speeds ``V_mps, Vpost_mps``; e.g. from
:func:`model.simulate.simulate_scene`) is turned into the signal that piezo sensors
under the plate would record (seed paper Sec. 2.1):

1. *Schedule.* Drop d is released at ``T_d``: the first at ``[drops] lead_in_s``, each
   next one ``[drops] pause_s`` after the last impact of the previous drop (the fan
   pushes the ball away and the robot picks it up). Impact j happens at
   ``t_impact = T_d + t_s`` at plate position ``(drop_x_m + x_m, drop_y_m + y_m)``.
2. *Force pulse.* A Hertz pulse F = F_max sin(pi t/t_c)^(3/2) that *starts* at
   t_impact (first touch), with t_c from the ball and plate materials and the contact
   normal speed (``Vn_mps`` if the table has it, else ``V_mps``), and impulse
   P = M (V + V') = M V (1 + eps) (:mod:`acoustics.plate`), or the table's own normal
   impulse ``impulse_Ns`` when present (model.simulate's, with the body's exact mass:
   a dumbbell's differs from the sphere of ``[ball]``). t_c uses the sphere of
   ``[ball]`` (radius and mass) for every body: for a dumbbell the contacting sphere;
   for a rough sphere the macroscopic sphere (the asperity is flattened at once).
3. *Plate.* The pulse drives the plate's bending modes (Kirchhoff modes of the plate, or
   modes given explicitly); the sensor output is the bending (areal) strain of the
   plate's lower surface at the sensor (what a bonded piezo disc measures) times
   ``[recording] gain``. The signal reaches sensor c after the travel time
   ``distance / c_flex``: its onset, ``tau = t_impact + distance / c_flex``, is the
   true arrival time of the truth table. How the modes are summed is ``[plate] field``
   (*Wave field* below): ``"coherent"`` (default) every mode starts in phase at tau,
   a sharp onset; ``"modal"`` the signed modal sum, whose onset at tau is weak.
4. *Exact onsets.* Each mode's response is evaluated in closed form at the exact
   sample times t_n = n / fs: for samples inside the contact
   Im[b exp(lambda u) G(u)] with G the partial pulse integral (Gauss-Legendre, spectral
   accuracy), after the contact a damped complex exponential advanced by the exact
   factor exp(lambda / fs) per sample. Nothing is rounded to the sample grid: the
   fractional position of each onset is in the phases of the sampled modes.
   *Band-limiting:* only modes below 0.45 fs are kept, so every retained mode is a
   narrow line well inside the band; the pulse (t_c ~ 20 us for steel) is broadband
   and is rendered exactly, not low-pass filtered, so the samples are those of the
   continuous signal of the retained modes (each mode starts smoothly, with the phase
   of a displacement, so its spectrum falls as 1/f^2 above the mode; the residual
   aliasing, against a 16x oversampled, FIR-filtered and decimated rendering, is
   4.4e-4 relative RMS at the onset and 4.5e-7 after 2 ms: tests/test_synth.py,
   benchmarks/bench_synth.py; no anti-alias FIR is applied and no pre-ringing appears
   before an onset). The samples before an onset are exactly those of the earlier
   impacts (zero on a silent plate).
5. *Overlap, noise, clipping.* Ring-downs superpose; ``[noise]`` adds white, pink,
   brown noise, mains hum with harmonics and a DC offset; ``[drops]`` adds a burst of
   low-passed noise (robot arm, fan) in each pause; ``[recording] clip_level``
   saturates the signal (without it a PCM signal beyond full scale is an error).

*Wave field* (``[plate] field``). The exact response of the plate at the sensor is the
signed modal sum over k of phi_k(x0) phi_k(xs) x (mode k's response): it already
contains the propagation (a dispersive flexural wave, fast high frequencies first, and
every reflection), so delaying it once more by d / c, as ``"modal"`` does, gives a
signal whose modes mostly cancel at tau: only a weak oscillation near the mode cut-off
starts there (median 4-13 % of the peak in its first samples) and the main lobes follow
150-250 us later, at a lag that changes with the impact location. ``"modal"`` is kept,
bit for bit, as it was. ``"coherent"`` is a phenomenological model of what a piezo under
a plate records (a sharp direct arrival followed by a long reverberant ring-down): the
direct wave arrives at ``tau = t_impact + d / c`` and from then on the sensor rings in
the plate's modes, every mode starting in phase at the arrival, with the amplitude
abs(phi_k(x0) phi_k(xs)) x (the mode's response to the Hertz pulse), i.e. b_k is replaced
by abs(b_k) (:meth:`acoustics.plate.PlateModes.response_per_impulse` ``coherent=True``;
explicit ``mode_amplitudes`` likewise by their magnitudes). Everything else is the same
closed form: each mode Im[abs(b_k) exp(lambda_k u) G_k(u)], u = t - tau, evaluated at the
exact sample times, modes below 0.45 fs only, the Hertz pulse shaping the rise (t^(7/2)
inside the contact; the modes add coherently, so the first extremum comes within ~t_c +
1 / (2 f_max) of tau). *Kept:* the travel delay d / c (the onset is at tau exactly, to
the fraction of a sample), location-dependent mode amplitudes abs(phi(x0) phi(xs)) (the
spectrum and loudness change as the ball moves; an impact near a nodal line of a mode
does not excite it), the Hertz pulse (duration t_c(V), amplitude proportional to the
impulse, higher modes gaining with V as t_c ~ V^(-1/5)), modal frequencies and decay
times; the RMS amplitude over modes (truth ``amplitude``) is the same as ``"modal"``'s.
*Dropped:* the dispersion of the direct wave (every frequency arrives at d / c; the
phase speed at ``reference_frequency_Hz`` is the one speed), the relative phases of the
modes that encode the geometry (hence reflections as separate arrivals), and the sign of
phi phi. Consequences, measured (tests/test_synth.py, benchmarks/bench_synth.py): (i)
the onset is broadband, so the direct sampling of the continuous signal aliases more
than ``"modal"``: 3.1e-2 relative RMS against the 16x oversampled, filtered reference
over the first 30 ms (9 % of the peak in the first samples), still 4.7e-7 after 2 ms;
(ii) the Kirchhoff frequencies of a simply supported plate are commensurate (f_mn
proportional to (m/a)^2 + (n/b)^2), so modes that start in phase come back into phase:
the coherent onset partly refocuses at rational fractions of the period a^2 / C (C =
(pi/2) sqrt(D / (rho h)); 7.5 ms for the 30 cm steel plate, 19 ms for the 60 cm glass
plate); ``bouncelab analyse`` reports some refocusings after the last impacts of a drop
as ``isolated`` detections (sample scenes: 0-30 per recording, 0-37 dB below the last
impact before them, which is weak and late).

Rendering runs in blocks (bounded memory for any length); the mode states are carried
from block to block and noise is drawn in fixed chunks from seeds derived from the
generator, so the samples do not depend on the block length (bit for bit). Numerical
detail: a mode state is advanced by repeated multiplication with exp(lambda / fs); the
rounding error grows ~1e-16 per sample relative to the state, while the state itself
decays (tested against the closed form to 1e-9 after 15 ms). When every mode has decayed
below 1e-13 full scale the states are set to zero until the next impact.

Not modelled: the dispersion of the arrival (one speed for all modes; ``"modal"``
keeps the dispersion inside the modal sum but adds the delay d / c on top), plate boundary
conditions other than simply supported, the sensor's own resonance and size, the
change of t_c by the inelasticity.

Counts: the number of drops is the number of sequences in the impact table;
``[drops] count``, when given, sets ``[drop] count`` for the simulation (and a
``[drop] count`` other than 1 that disagrees with it is an error).

References
----------
Seed paper Sec. 2.1 (set-up) and Eq. (2) (V and eps from the impact times).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pandas as pd
from numba import njit
from scipy import signal

from acoustics import plate as _plate
from acoustics.scene import validate_measurement_sections
from acoustics.sequence import eps_and_error
from model.atomic import atomic_path, write_csv
from model.constants import G_MPS2  # gravity of Eq. (2) in the truth table
from model.errors import ParameterError, SceneError

__all__ = [
    "SynthSetup",
    "check_measurement_scene",
    "schedule_impacts",
    "render_blocks",
    "render_recording",
    "synthesise_scene",
    "simulation_scene",
    "truth_table",
    "G_MPS2",
]

F_LIMIT = 0.45  # keep modes below 0.45 fs (a margin below Nyquist)
DORMANT_FS = 1e-13  # a mode whose output falls below 1e-13 full scale is set to zero
NOISE_CHUNK = 1 << 16  # noise is drawn in chunks of 65536 samples (block-size independent)
BROWN_CORNER_HZ = 10.0  # brown noise: 1/f^2 above 10 Hz (leaky integrator)
REQUIRED_COLUMNS = ("sequence", "i", "t_s", "V_mps", "Vpost_mps")
CLIP_WINDOW_S = 0.02  # an impact "clipped" if channel 0 clips within 20 ms of its arrival


# --------------------------------------------------------------------------- set-up
@dataclass
class SynthSetup:
    """Everything the renderer needs, resolved from a validated scene."""

    fs_Hz: int
    modes: _plate.PlateModes
    sensors: list[tuple[float, float]]
    n_channels: int
    wave_speed_mps: float
    gain: float
    clip_level: float | None
    subtype: str
    format: str
    mass_kg: float
    radius_m: float
    E_eff_Pa: float
    drop_xy_m: tuple[float, float]
    noise: dict | None
    drops: dict
    plate_size_m: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    wave_field: str = "coherent"  # [plate] field: "coherent" or "modal" (module docstring)


def _resolve(scene, section, key, fallback_section, fallback_key, default):
    """Value of [section] key, else [fallback_section] fallback_key, else default."""
    own = scene.get(section, {}).get(key)
    other = scene.get(fallback_section, {}).get(fallback_key)
    if own is not None and other is not None and not math.isclose(own, other, rel_tol=1e-12):
        raise SceneError(
            f"[{section}] {key} = {own:g} disagrees with [{fallback_section}] "
            f"{fallback_key} = {other:g}: give it once"
        )
    if own is not None:
        return own
    return other if other is not None else default


def check_measurement_scene(scene: dict) -> SynthSetup:
    """Cross-key checks of the measurement side of a validated scene; resolve defaults.

    Parameters
    ----------
    scene : dict
        Validated scene: the sections of :mod:`model.scene` and :mod:`acoustics.scene`
        (``bouncelab.scene.load_scene`` reads and validates a scene file).

    Returns
    -------
    SynthSetup

    Raises
    ------
    SceneError
        Naming the key: missing [ball]; list lengths of explicit modes or sensors;
        sensor or release point outside the plate; channels fewer than sensors; FLAC with
        a subtype FLAC cannot store; [drops] count against [drop] count.
    """
    if "ball" not in scene:
        raise SceneError(
            "[ball] section is required by synth (radius_m and mass_kg or "
            "density_kgpm3 set the impulse and the Hertz contact)"
        )
    defaults = validate_measurement_sections({"plate": {}, "recording": {}, "drops": {}})
    pl = {**defaults["plate"], **scene.get("plate", {})}
    rec = {**defaults["recording"], **scene.get("recording", {})}
    drops = {**defaults["drops"], **scene.get("drops", {})}
    ball = scene["ball"]
    R = ball["radius_m"]
    if ball.get("mass_kg") is not None and ball.get("density_kgpm3") is not None:
        raise SceneError("[ball] mass_kg and density_kgpm3 are both given: give one")
    if ball.get("mass_kg") is not None:
        M = ball["mass_kg"]
    elif ball.get("density_kgpm3") is not None:
        M = ball["density_kgpm3"] * 4.0 / 3.0 * math.pi * R**3
    else:
        raise SceneError("[ball] mass_kg: give mass_kg or density_kgpm3")

    E_p = _resolve(
        scene,
        "plate",
        "youngs_modulus_Pa",
        "material",
        "plate_youngs_modulus_Pa",
        _plate.STEEL["youngs_modulus_Pa"],
    )
    nu_p = _resolve(
        scene,
        "plate",
        "poisson_ratio",
        "material",
        "plate_poisson_ratio",
        _plate.STEEL["poisson_ratio"],
    )
    rho_p = (
        pl["density_kgpm3"] if pl["density_kgpm3"] is not None else _plate.STEEL["density_kgpm3"]
    )
    a, b, h = pl["length_x_m"], pl["length_y_m"], pl["thickness_m"]
    if "material" in scene:  # Hertz contact of the ball's material with the plate
        E_eff = _plate.effective_modulus(
            scene["material"]["youngs_modulus_Pa"], scene["material"]["poisson_ratio"], E_p, nu_p
        )
    else:  # no [material]: rigid ball, the plate alone deforms
        E_eff = _plate.effective_modulus(E_p, nu_p)

    fs = rec["sample_rate_Hz"]
    f_max = F_LIMIT * fs
    modal_mass = rho_p * h * a * b / 4.0
    if pl["frequencies_Hz"] is not None:
        freq = np.asarray(pl["frequencies_Hz"], dtype=float)
        for key in ("decay_times_s", "mode_amplitudes"):
            if pl[key] is not None and len(pl[key]) not in (1, freq.size):
                raise SceneError(
                    f"[plate] {key}: needs 1 or {freq.size} entries (one per "
                    f"frequencies_Hz), got {len(pl[key])}"
                )
        decay = (
            np.asarray(pl["decay_times_s"], dtype=float)
            if pl["decay_times_s"] is not None
            else 2.0 / (pl["loss_factor"] * 2.0 * np.pi * freq)
        )
        D = _plate.bending_stiffness(thickness_m=h, youngs_modulus_Pa=E_p, poisson_ratio=nu_p)
        modes = _plate.explicit_modes(
            freq,
            decay_s=decay,
            amplitude=pl["mode_amplitudes"],
            f_max_Hz=f_max,
            max_modes=pl["max_modes"],
            length_x_m=a,
            length_y_m=b,
            modal_mass_kg=modal_mass,
            thickness_m=h,
            default_amplitude=0.5 * h * math.sqrt(rho_p * h / D) / modal_mass,
        )
    else:
        for key in ("decay_times_s", "mode_amplitudes"):
            if pl[key] is not None:
                raise SceneError(f"[plate] {key}: only with explicit frequencies_Hz")
        try:
            modes = _plate.kirchhoff_modes(
                length_x_m=a,
                length_y_m=b,
                thickness_m=h,
                youngs_modulus_Pa=E_p,
                density_kgpm3=rho_p,
                poisson_ratio=nu_p,
                loss_factor=pl["loss_factor"],
                f_max_Hz=f_max,
                max_modes=pl["max_modes"],
                frequency_jitter=pl["frequency_jitter"],
            )
        except ParameterError as exc:
            raise SceneError(f"[plate] thickness_m: {exc}") from None
    if modes.freq_Hz.size == 0:
        raise SceneError(
            f"[plate] frequencies_Hz: no mode below 0.45 x sample rate "
            f"= {f_max:g} Hz; raise [recording] sample_rate_Hz"
        )

    xs, ys = pl["sensor_x_m"], pl["sensor_y_m"]
    if len(xs) != len(ys):
        raise SceneError(
            f"[plate] sensor_y_m: needs as many entries as sensor_x_m ({len(xs)}), got {len(ys)}"
        )
    for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
        if not (0.0 <= x <= a and 0.0 <= y <= b):
            raise SceneError(
                f"[plate] sensor_x_m: sensor {k} at ({x:g}, {y:g}) m is outside "
                f"the {a:g} x {b:g} m plate"
            )
    if rec["channels"] < len(xs):
        raise SceneError(
            f"[recording] channels: {rec['channels']} is fewer than the "
            f"{len(xs)} sensors of [plate] sensor_x_m"
        )
    if rec["format"] == "FLAC" and rec["subtype"] not in ("PCM_16", "PCM_24"):
        raise SceneError(
            f"[recording] subtype: FLAC stores PCM_16 or PCM_24, got "
            f'{rec["subtype"]!r} (use format = "WAV")'
        )
    dx = pl["drop_x_m"] if pl["drop_x_m"] is not None else a / 2.0
    dy = pl["drop_y_m"] if pl["drop_y_m"] is not None else b / 2.0
    if dx > a or dy > b:
        raise SceneError(
            f"[plate] drop_x_m: release point ({dx:g}, {dy:g}) m is outside the "
            f"{a:g} x {b:g} m plate"
        )
    if pl["wave_speed_mps"] is not None:
        c = pl["wave_speed_mps"]
    else:
        c = float(
            _plate.flexural_wave_speed(
                pl["reference_frequency_Hz"],
                thickness_m=h,
                youngs_modulus_Pa=E_p,
                density_kgpm3=rho_p,
                poisson_ratio=nu_p,
            )
        )
    n_drop = scene.get("drop", {}).get("count", 1)
    if drops["count"] is not None and n_drop not in (1, drops["count"]):
        raise SceneError(
            f"[drops] count = {drops['count']} disagrees with [drop] count = "
            f"{n_drop}: give the number of drops once"
        )
    notes = []
    if modes.m is not None:
        for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
            if min(x, a - x, y, b - y) < 1e-9 * max(a, b):
                notes.append(
                    f"sensor {k} is on the plate edge, where every mode of the "
                    "simply supported plate vanishes: its channel is silent"
                )
    if modes.n_dropped:
        notes.append(
            f"{modes.n_dropped} modes dropped (above {f_max:g} Hz or beyond "
            f"max_modes = {pl['max_modes']})"
        )
    return SynthSetup(
        fs_Hz=fs,
        modes=modes,
        sensors=list(zip(xs, ys, strict=True)),
        n_channels=rec["channels"],
        wave_speed_mps=c,
        gain=rec["gain"],
        clip_level=rec["clip_level"],
        subtype=rec["subtype"],
        format=rec["format"],
        mass_kg=M,
        radius_m=R,
        E_eff_Pa=E_eff,
        drop_xy_m=(dx, dy),
        noise=scene.get("noise"),
        drops=drops,
        plate_size_m=(a, b),
        notes=notes,
        wave_field=pl["field"],
    )


def simulation_scene(scene: dict) -> dict:
    """The scene handed to the simulation: ``[drops] count`` (if given) sets ``[drop] count``."""
    count = scene.get("drops", {}).get("count")
    if count is None or "drop" not in scene:
        return scene
    out = dict(scene)
    out["drop"] = {**scene["drop"], "count": count}
    return out


# --------------------------------------------------------------------------- schedule
def _valid_impacts(impacts: pd.DataFrame) -> pd.DataFrame:
    if not isinstance(impacts, pd.DataFrame):
        raise ParameterError(f"impacts must be a pandas DataFrame, got {type(impacts).__name__}")
    if len(impacts) == 0:  # nothing to render is not an error
        return pd.DataFrame({c: pd.Series(dtype=float) for c in (*REQUIRED_COLUMNS, "x_m", "y_m")})
    missing = [c for c in REQUIRED_COLUMNS if c not in impacts.columns]
    if missing:
        raise ParameterError(f"impact table lacks columns {', '.join(missing)}")
    df = impacts.copy()
    for col in ("x_m", "y_m"):
        if col not in df.columns:
            df[col] = 0.0
    num = df[["t_s", "V_mps", "Vpost_mps", "x_m", "y_m"]].to_numpy(dtype=float)
    if not np.all(np.isfinite(num)):
        raise ParameterError("impact table has NaN or infinite t_s, V_mps, Vpost_mps, x_m or y_m")
    V = df["V_mps"].to_numpy(dtype=float)
    Vn = df["Vn_mps"].to_numpy(dtype=float) if "Vn_mps" in df.columns else V
    if np.any((V <= 0) & ~(Vn > 0)):  # a dumbbell's centre may rise while its contact hits
        raise ParameterError(
            "impact table: V_mps (pre-impact downward speed) must be > 0 "
            "(or the contact speed Vn_mps)"
        )
    if np.any(df["t_s"].to_numpy() < 0):
        raise ParameterError("impact table: t_s (time since release) must be >= 0")
    df = df.sort_values(["sequence", "t_s"], kind="stable").reset_index(drop=True)
    return df


def schedule_impacts(impacts: pd.DataFrame, setup: SynthSetup) -> tuple[pd.DataFrame, dict]:
    """Place the drops on the recording's time axis; compute pulses and arrival times.

    Returns
    -------
    table : DataFrame
        One row per impact, in time order, with ``t_impact_s`` (absolute, s),
        plate coordinates ``x_m, y_m``, ``impulse_Ns``, ``contact_time_s``,
        ``peak_force_N`` and per sensor c the distance ``distance_m`` / arrival
        ``tau_s`` (c = 0) and ``tau_ch{c}_s`` (c >= 1).
    timing : dict
        ``duration_s``, ``n_samples``, ``release_s`` (list), ``pauses_s`` (list of
        (start, length) of the pick-up bursts), ``notes``.

    A drop whose ball leaves the plate ends there: its impacts from the first one off the
    plate on are removed (and said in ``notes``); a first impact off the plate is an error.
    """
    df = _valid_impacts(impacts)
    dr = setup.drops
    if dr["count"] is not None and df.size and df["sequence"].nunique() != dr["count"]:
        raise SceneError(
            f"[drops] count = {dr['count']} but the impact table has "
            f"{df['sequence'].nunique()} drops"
        )
    # plate coordinates; a ball that leaves the plate ends its drop there (it rolls off)
    notes = []
    df["x_m"] = df["x_m"] + setup.drop_xy_m[0]
    df["y_m"] = df["y_m"] + setup.drop_xy_m[1]
    a, b = setup.plate_size_m
    off = ((df["x_m"] < 0) | (df["x_m"] > a) | (df["y_m"] < 0) | (df["y_m"] > b)).to_numpy()
    if off.any():
        gone = pd.Series(off).groupby(df["sequence"].to_numpy()).cummax().to_numpy()
        for seq, grp in df[gone].groupby("sequence", sort=True):
            notes.append(
                f"drop {seq} leaves the {a:g} x {b:g} m plate at impact "
                f"{int(grp['i'].iloc[0])}: its {len(grp)} impacts from there on "
                "are not recorded"
            )
        if gone[
            df["i"].to_numpy() == df.groupby("sequence")["i"].transform("min").to_numpy()
        ].any():
            raise SceneError(
                "[plate] drop_x_m: a drop's first impact is off the plate; move "
                "the release point or reduce [drop] horizontal_spread_m"
            )
        df = df[~gone].reset_index(drop=True)
    release, bursts = [], []
    t_rel = dr["lead_in_s"]
    t_abs = np.empty(len(df))
    last = t_rel
    for k, (_, grp) in enumerate(df.groupby("sequence", sort=True)):
        if k:
            t_rel = last + dr["pause_s"]
            dur = min(dr["pickup_duration_s"], dr["pause_s"])
            if dr["pickup_noise_rms"] > 0 and dur > 0:
                bursts.append((last + 0.5 * (dr["pause_s"] - dur), dur))
        release.append(t_rel)
        t_abs[grp.index] = t_rel + grp["t_s"].to_numpy()
        last = t_abs[grp.index].max()
    df["t_impact_s"] = t_abs
    V = df["V_mps"].to_numpy(dtype=float)
    Vn = df["Vn_mps"].to_numpy(dtype=float) if "Vn_mps" in df.columns else V
    Vn = np.where(np.isfinite(Vn) & (Vn > 0), Vn, V)  # contact normal speed for Hertz
    P = setup.mass_kg * (V + df["Vpost_mps"].to_numpy(dtype=float))
    if "impulse_Ns" in df.columns:  # the simulation's normal impulse (its body's own mass)
        P_sim = df["impulse_Ns"].to_numpy(dtype=float)
        P = np.where(np.isfinite(P_sim), P_sim, P)
    if np.any(P < 0):
        raise ParameterError("impact table: V_mps + Vpost_mps < 0 (negative normal impulse)")
    tc = _plate.hertz_contact_time(
        Vn, mass_kg=setup.mass_kg, radius_m=setup.radius_m, E_eff_Pa=setup.E_eff_Pa
    )
    df["impulse_Ns"] = P
    df["contact_time_s"] = tc
    df["peak_force_N"] = _plate.pulse_peak_force(P, tc)
    for c, (sx, sy) in enumerate(setup.sensors):
        d = np.hypot(df["x_m"].to_numpy() - sx, df["y_m"].to_numpy() - sy)
        name = "tau_s" if c == 0 else f"tau_ch{c}_s"
        if c == 0:
            df["distance_m"] = d
            df["travel_time_s"] = d / setup.wave_speed_mps
        df[name] = df["t_impact_s"] + d / setup.wave_speed_mps
    end = df[[n for n in df.columns if n.startswith("tau")]].to_numpy().max() if len(df) else t_rel
    duration = float(end + dr["tail_s"])
    n_samples = int(math.ceil(duration * setup.fs_Hz - 1e-6))  # 1e-6: float noise of sums
    order = np.argsort(df["t_impact_s"].to_numpy(), kind="stable")
    df = df.iloc[order].reset_index(drop=True)
    return df, {
        "duration_s": n_samples / setup.fs_Hz,
        "n_samples": n_samples,
        "release_s": release,
        "pauses_s": bursts,
        "notes": notes,
    }


def truth_table(scheduled: pd.DataFrame, setup: SynthSetup, *, g_mps2: float = G_MPS2):
    """The truth table: the columns of ``bouncelab analyse`` from the true arrival times.

    ``tau_s`` is the true arrival time at sensor 0; per drop ``dtau_s = tau_i - tau_{i-1}``,
    ``V_mps = (g/2) dtau_s`` and ``eps = dtau_{i+1} / dtau_i`` (seed paper Eq. (2)), i.e.
    what a perfect detector would report; ``eps_true = Vpost/V`` and ``V_true_mps`` are
    from the simulated velocities. ``amplitude`` is gain * sqrt(sum_k abs(b_k G_k)^2), the
    RMS over modes of the initial mode amplitudes at sensor 0 (full scale).
    """
    df = scheduled
    rows = []
    for _, grp in df.groupby("sequence", sort=True):
        grp = grp.sort_values("t_impact_s", kind="stable")
        tau = grp["tau_s"].to_numpy()
        dtau, V, _, eps, _ = eps_and_error(tau, np.zeros_like(tau), g_mps2=g_mps2)
        g = grp.assign(dtau_s=dtau, V_mps_eq2=V, eps_eq2=eps)
        rows.append(g)
    if not rows:
        cols = [
            "sequence",
            "i",
            "tau_s",
            "dtau_s",
            "V_mps",
            "eps",
            "t_impact_s",
            "x_m",
            "y_m",
            "eps_true",
            "V_true_mps",
            "Vpost_true_mps",
            "amplitude",
        ]
        return pd.DataFrame({c: pd.Series(dtype=float) for c in cols})
    t = pd.concat(rows).sort_values("t_impact_s", kind="stable").reset_index(drop=True)
    sx, sy = setup.sensors[0]
    amp = np.empty(len(t))
    for lo in range(0, len(t), 256):  # in chunks: memory independent of the impact count
        sl = slice(lo, lo + 256)
        b = setup.modes.response_per_impulse(
            t["x_m"].to_numpy()[sl], t["y_m"].to_numpy()[sl], sensor_x_m=sx, sensor_y_m=sy
        )
        G = _plate.pulse_integral(
            setup.modes.lam,
            impulse_Ns=t["impulse_Ns"].to_numpy()[sl],
            contact_time_s=t["contact_time_s"].to_numpy()[sl],
        )
        amp[sl] = setup.gain * np.sqrt(np.sum(np.abs(b * G) ** 2, axis=1))
    out = pd.DataFrame(
        {
            "sequence": t["sequence"].to_numpy(),
            "i": t["i"].to_numpy(),
            "tau_s": t["tau_s"].to_numpy(),
            "dtau_s": t["dtau_s"].to_numpy(),
            "V_mps": t["V_mps_eq2"].to_numpy(),
            "eps": t["eps_eq2"].to_numpy(),
            "t_impact_s": t["t_impact_s"].to_numpy(),
            "x_m": t["x_m"].to_numpy(),
            "y_m": t["y_m"].to_numpy(),
            "eps_true": np.where(
                t["V_mps"] > 0, t["Vpost_mps"] / t["V_mps"].where(t["V_mps"] > 0, np.nan), np.nan
            ),
            "V_true_mps": t["V_mps"].to_numpy(),
            "Vpost_true_mps": t["Vpost_mps"].to_numpy(),
            "impulse_Ns": t["impulse_Ns"].to_numpy(),
            "contact_time_s": t["contact_time_s"].to_numpy(),
            "peak_force_N": t["peak_force_N"].to_numpy(),
            "distance_m": t["distance_m"].to_numpy(),
            "travel_time_s": t["travel_time_s"].to_numpy(),
            "amplitude": amp,
        }
    )
    for c in range(1, len(setup.sensors)):
        out[f"tau_ch{c}_s"] = t[f"tau_ch{c}_s"].to_numpy()
    if "part" in t.columns:
        out["part"] = t["part"].to_numpy()
    return out


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def _modal_block(y, zr, zi, rr, ri, n_start, ev_n, ev_E, thr2):
    """Add sum_k Im Z_k[n] to y[n] over one block; Z_k[n+1] = rho_k Z_k[n] + injections.

    y (nb,) float64 accumulates; zr, zi (K,) real and imaginary parts of the mode states
    at the block's first sample (before its injections), updated in place to the states
    at the next block's first sample; rr, ri (K,) the per-sample factors rho_k =
    exp(lambda_k / fs); n_start the absolute index of the block's first sample; ev_n (E,)
    sorted sample indices in the block and ev_E (E, K) the injected complex values.

    Samples are computed mode-inner (independent recursions, vectorisable) with four
    partial sums in a fixed order. At absolute sample indices that are multiples of 64,
    if every mode is below thr2 (|Z|^2) all states are set to exactly zero and the
    loop jumps to the next injection (exact: zero stays zero). All of this depends on
    absolute indices only, so the samples do not depend on the blocking.
    """
    nb = y.size
    K = zr.size
    n_ev = ev_n.size
    p = 0
    n = 0
    while n < nb:
        while p < n_ev and ev_n[p] == n:
            for k in range(K):
                zr[k] += ev_E[p, k].real
                zi[k] += ev_E[p, k].imag
            p += 1
        if (n_start + n) % 64 == 0:
            quiet = True
            for k in range(K):
                if zr[k] * zr[k] + zi[k] * zi[k] >= thr2:
                    quiet = False
                    break
            if quiet:
                for k in range(K):
                    zr[k] = 0.0
                    zi[k] = 0.0
                if p < n_ev:
                    n = ev_n[p]
                    continue
                return
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        k = 0
        while k + 3 < K:
            s0 += zi[k]
            s1 += zi[k + 1]
            s2 += zi[k + 2]
            s3 += zi[k + 3]
            k += 4
        while k < K:
            s0 += zi[k]
            k += 1
        y[n] += (s0 + s1) + (s2 + s3)
        for k in range(K):
            a = zr[k] * rr[k] - zi[k] * ri[k]
            zi[k] = zr[k] * ri[k] + zi[k] * rr[k]
            zr[k] = a
        n += 1


def _impact_events(row_tau, row_tc, row_P, b, lam, fs):
    """Injection and in-contact samples of one impact at one sensor.

    Returns (n_c, E (K,), n_partial (p,), v_partial (p,)): the first sample at or after the
    end of the contact n_c and the state b G(t_c) exp(lambda (t_nc - tau)) injected there;
    the samples inside the contact and their exact values sum_k Im[b exp(lambda u) G(u)].
    """
    t_end = row_tau + row_tc
    n_c = math.ceil(t_end * fs)
    while n_c / fs < t_end:  # guard the float rounding of ceil
        n_c += 1
    while (n_c - 1) / fs >= t_end:
        n_c -= 1
    G = _plate.pulse_integral(lam, impulse_Ns=row_P, contact_time_s=row_tc)[0]
    E = b * G * np.exp(lam * (n_c / fs - row_tau))
    n0 = math.ceil(row_tau * fs)
    while n0 / fs < row_tau:
        n0 += 1
    n_part = np.arange(n0, n_c)
    if n_part.size:
        u = n_part / fs - row_tau
        Gp = _plate.pulse_integral(
            lam, impulse_Ns=np.full(u.size, row_P), contact_time_s=np.full(u.size, row_tc), upto_s=u
        )
        v_part = np.sum(np.imag(b[None, :] * np.exp(lam[None, :] * u[:, None]) * Gp), axis=1)
    else:
        v_part = np.zeros(0)
    return n_c, E, n_part, v_part


# --------------------------------------------------------------------------- noise
@lru_cache(maxsize=8)
def _pink_filter():
    """IIR approximation of 1/f noise (J. O. Smith's -3 dB/octave filter) and its RMS gain."""
    b = np.array([0.049922035, -0.095993537, 0.050612699, -0.004408786])
    a = np.array([1.0, -2.494956002, 2.017265875, -0.522189400])
    imp = np.zeros(1 << 17)
    imp[0] = 1.0
    h = signal.lfilter(b, a, imp)
    return b, a, float(np.sqrt(np.sum(h * h)))


class _NoiseStream:
    """Unit-RMS noise of one kind for one channel, drawn in fixed chunks (block independent)."""

    def __init__(self, seed: int, channel: int, kind: str, fs: float, cutoff_Hz=None):
        self.seed, self.channel, self.kind = seed, channel, kind
        self.stream = {"white": 1, "pink": 2, "brown": 3, "pickup": 4}[kind]
        if kind == "pink":
            self.b, self.a, self.norm = _pink_filter()
        elif kind in ("brown", "pickup"):
            fc = BROWN_CORNER_HZ if kind == "brown" else cutoff_Hz
            r = math.exp(-2.0 * math.pi * fc / fs)
            self.b = np.array([1.0 - r]) if kind == "pickup" else np.array([1.0])
            self.a = np.array([1.0, -r])
            self.norm = self.b[0] / math.sqrt(1.0 - r * r)
        else:
            self.b = self.a = None
            self.norm = 1.0
        self.zi = None
        self.chunk = -1
        self.buf = np.zeros(0)
        self.pos = 0  # absolute sample index of buf[0]

    def _next_chunk(self):
        self.chunk += 1
        gen = np.random.default_rng(
            np.random.SeedSequence([self.seed, self.channel, self.stream, self.chunk])
        )
        x = gen.standard_normal(NOISE_CHUNK)
        if self.b is not None:
            if self.zi is None:
                self.zi = np.zeros(max(len(self.a), len(self.b)) - 1)
                # start in the stationary state: run the filter through one warm-up chunk
                warm = np.random.default_rng(
                    np.random.SeedSequence([self.seed, self.channel, self.stream, 1 << 40])
                ).standard_normal(NOISE_CHUNK)
                _, self.zi = signal.lfilter(self.b, self.a, warm, zi=self.zi)
            x, self.zi = signal.lfilter(self.b, self.a, x, zi=self.zi)
        return x / self.norm

    def take(self, n0: int, n1: int) -> np.ndarray:
        """Samples n0..n1-1 (consecutive calls must not go back before the current chunk)."""
        out = np.empty(n1 - n0)
        k = 0
        while n0 + k < n1:
            i = n0 + k - self.pos
            if i >= self.buf.size:
                self.pos += self.buf.size
                self.buf = self._next_chunk()
                continue
            m = min(self.buf.size - i, n1 - n0 - k)
            out[k : k + m] = self.buf[i : i + m]
            k += m
        return out


# --------------------------------------------------------------------------- rendering
def render_blocks(
    scheduled: pd.DataFrame,
    timing: dict,
    setup: SynthSetup,
    *,
    seed: int,
    block_samples: int = 1 << 16,
) -> Iterator[np.ndarray]:
    """Yield the recording block by block, each block an array of shape (n, channels).

    Parameters
    ----------
    scheduled, timing : from :func:`schedule_impacts`.
    setup : SynthSetup
    seed : int
        Seed of every random stream (noise, hum phases); the samples depend on it and on
        nothing else (not on ``block_samples``).
    block_samples : int
        Samples per block (memory ~ block_samples x (channels + modes) x 16 B plus the
        events of the impacts in the block).
    """
    if block_samples < 1:
        raise ParameterError(f"block_samples must be >= 1, got {block_samples}")
    fs = float(setup.fs_Hz)
    modes = setup.modes
    lam = modes.lam
    rho = np.exp(lam / fs)
    thr2 = (DORMANT_FS / setup.gain) ** 2
    n_total = timing["n_samples"]
    C = setup.n_channels
    n_sens = len(setup.sensors)
    K = lam.size
    coherent = setup.wave_field == "coherent"
    # per-sensor impact arrays sorted by arrival time
    per = []
    tc_all = scheduled["contact_time_s"].to_numpy()
    P_all = scheduled["impulse_Ns"].to_numpy()
    x_all = scheduled["x_m"].to_numpy()
    y_all = scheduled["y_m"].to_numpy()
    max_part = int(math.ceil(tc_all.max() * fs)) + 2 if len(scheduled) else 0
    for c in range(n_sens):
        tau = scheduled["tau_s" if c == 0 else f"tau_ch{c}_s"].to_numpy()
        order = np.argsort(tau + tc_all, kind="stable")
        nc_approx = np.ceil((tau[order] + tc_all[order]) * fs).astype(np.int64)
        sx, sy = setup.sensors[c]
        per.append((order, tau, nc_approx, sx, sy))
    Zr = np.zeros((n_sens, K))  # mode states (real, imaginary parts) per sensor
    Zi = np.zeros((n_sens, K))
    noise = setup.noise or {}
    streams = []
    for c in range(C):
        s = {}
        for kind in ("white", "pink", "brown"):
            if noise.get(f"{kind}_rms", 0.0) > 0:
                s[kind] = _NoiseStream(seed, c, kind, fs)
        if timing["pauses_s"]:
            s["pickup"] = _NoiseStream(
                seed, c, "pickup", fs, cutoff_Hz=min(setup.drops["pickup_cutoff_Hz"], 0.45 * fs)
            )
        streams.append(s)
    hum_amp = noise.get("hum_amplitude", 0.0)
    if hum_amp > 0:
        ph = np.random.default_rng(np.random.SeedSequence([seed, 0, 5])).uniform(
            0, 2 * np.pi, noise["hum_harmonics"]
        )
    bursts = np.asarray(timing["pauses_s"], dtype=float).reshape(-1, 2)

    for n0 in range(0, n_total, block_samples):
        n1 = min(n0 + block_samples, n_total)
        nb = n1 - n0
        out = np.zeros((nb, C))
        t = np.arange(n0, n1) / fs
        for c in range(n_sens):
            order, tau, nc_approx, sx, sy = per[c]
            lo = np.searchsorted(nc_approx, n0 - 1, side="left")
            hi = np.searchsorted(nc_approx, n1 + max_part + 1, side="right")
            ev_n, ev_E, parts = [], [], []
            for j in order[lo:hi]:
                b = modes.response_per_impulse(
                    x_all[j], y_all[j], sensor_x_m=sx, sensor_y_m=sy, coherent=coherent
                )[0]
                n_c, E, n_part, v_part = _impact_events(tau[j], tc_all[j], P_all[j], b, lam, fs)
                if n0 <= n_c < n1:
                    ev_n.append(n_c - n0)
                    ev_E.append(E)
                m = (n_part >= n0) & (n_part < n1)
                if m.any():
                    parts.append((n_part[m] - n0, v_part[m]))
            y = np.zeros(nb)
            if ev_n:
                ev_n_a = np.asarray(ev_n, dtype=np.int64)
                srt = np.argsort(ev_n_a, kind="stable")
                ev_n_a = ev_n_a[srt]
                ev_E_a = np.ascontiguousarray(np.asarray(ev_E)[srt])
            else:
                ev_n_a = np.zeros(0, dtype=np.int64)
                ev_E_a = np.zeros((0, K), dtype=np.complex128)
            _modal_block(
                y, Zr[c], Zi[c], rho.real.copy(), rho.imag.copy(), n0, ev_n_a, ev_E_a, thr2
            )
            for idx, val in parts:
                y[idx] += val
            out[:, c] = setup.gain * y
        for c in range(C):
            s = streams[c]
            for kind in ("white", "pink", "brown"):
                if kind in s:
                    out[:, c] += noise[f"{kind}_rms"] * s[kind].take(n0, n1)
            if "pickup" in s:
                env = np.zeros(nb)
                t_lo, t_hi = n0 / fs, n1 / fs
                for start, dur in bursts[(bursts[:, 0] < t_hi) & (bursts.sum(axis=1) > t_lo)]:
                    m = (t >= start) & (t < start + dur)
                    env[m] += 0.5 * (1.0 - np.cos(2.0 * np.pi * (t[m] - start) / dur))
                w = s["pickup"].take(n0, n1)
                out[:, c] += setup.drops["pickup_noise_rms"] * math.sqrt(8.0 / 3.0) * env * w
            if hum_amp > 0:
                for k in range(noise["hum_harmonics"]):
                    out[:, c] += (
                        hum_amp
                        / (k + 1)
                        * np.sin(2.0 * np.pi * (k + 1) * noise["hum_Hz"] * t + ph[k])
                    )
            if noise.get("dc_offset", 0.0):
                out[:, c] += noise["dc_offset"]
        if setup.clip_level is not None:
            np.clip(out, -setup.clip_level, setup.clip_level, out=out)
        elif setup.subtype != "FLOAT":
            peak = float(np.max(np.abs(out))) if out.size else 0.0
            if peak > 1.0:
                raise SceneError(
                    f"[recording] gain: the signal reaches {peak:.3g} x full scale at "
                    f"t = {(n0 + int(np.argmax(np.max(np.abs(out), axis=1)))) / fs:.4f} s; lower "
                    "gain or set [recording] clip_level to let loud impacts clip"
                )
        yield out


def render_recording(
    impacts: pd.DataFrame, scene: dict, *, rng: np.random.Generator, block_samples: int = 1 << 16
):
    """Render an impact table as the recording the scene describes.

    Parameters
    ----------
    impacts : DataFrame
        One row per impact with at least ``sequence, i, t_s, V_mps, Vpost_mps``
        (optional ``x_m, y_m`` relative to the release point, ``Vn_mps`` for the contact).
    scene : dict
        Validated scene (sections ball, optional material, plate, recording, noise, drops).
    rng : numpy.random.Generator or int
        One integer is drawn from it: the seed of all noise streams.
    block_samples : int
        Render block length (does not change the samples).

    Returns
    -------
    blocks : iterator of ndarray, shape (n, channels)
        The samples in full-scale units, block by block.
    fs_Hz : int
    truth : DataFrame
        See :func:`truth_table`.
    """
    setup = check_measurement_scene(scene)
    scheduled, timing = schedule_impacts(impacts, setup)
    seed = int(np.random.default_rng(rng).integers(0, 2**63 - 1))
    truth = truth_table(scheduled, setup)
    truth.attrs.update(
        {
            "duration_s": timing["duration_s"],
            "n_samples": timing["n_samples"],
            "release_s": timing["release_s"],
            "notes": setup.notes + timing["notes"],
            "wave_speed_mps": setup.wave_speed_mps,
            "n_modes": int(setup.modes.freq_Hz.size),
        }
    )
    blocks = render_blocks(scheduled, timing, setup, seed=seed, block_samples=block_samples)
    return blocks, setup.fs_Hz, truth


def synthesise_scene(
    scene: dict,
    *,
    rng: np.random.Generator,
    out_path,
    truth_path=None,
    impacts: pd.DataFrame | None = None,
    block_samples: int = 1 << 16,
) -> dict:
    """Simulate the scene's drops, render the recording and write it (and the truth).

    The bounce sequences come from :func:`model.simulate.simulate_scene` (unless
    ``impacts`` is given). The recording is written atomically (temporary file, then
    moved); ``truth_path`` receives :func:`truth_table` as CSV with one more column,
    ``clipped`` (channel 0 reached ``[recording] clip_level`` within 20 ms of the arrival
    and before the next one). Returns a summary dict.
    """
    import soundfile as sf

    setup = check_measurement_scene(scene)
    rng = np.random.default_rng(rng)  # a Generator (used as is) or a seed
    if impacts is None:
        from model.simulate import simulate_scene

        impacts = simulate_scene(simulation_scene(scene), rng=rng)
    blocks, fs, truth = render_recording(impacts, scene, rng=rng, block_samples=block_samples)
    # which impacts clipped: a clipped sample of channel 0 within CLIP_WINDOW_S of the
    # arrival (and before the next arrival)
    start = np.ceil(truth["tau_s"].to_numpy() * fs).astype(np.int64)
    order = np.argsort(start, kind="stable")
    s_sorted = start[order]
    stop = np.minimum(
        np.append(s_sorted[1:], np.iinfo(np.int64).max), s_sorted + int(CLIP_WINDOW_S * fs)
    )
    clipped = np.zeros(len(truth), dtype=bool)
    peak, n0 = 0.0, 0
    with atomic_path(out_path) as tmp:
        with sf.SoundFile(
            tmp,
            "w",
            samplerate=fs,
            channels=setup.n_channels,
            subtype=setup.subtype,
            format=setup.format,
        ) as f:
            for blk in blocks:
                if blk.size:
                    peak = max(peak, float(np.max(np.abs(blk))))
                if setup.clip_level is not None and s_sorted.size:
                    idx = n0 + np.flatnonzero(np.abs(blk[:, 0]) >= setup.clip_level)
                    j = np.searchsorted(s_sorted, idx, side="right") - 1
                    ok = (j >= 0) & (idx < stop[np.maximum(j, 0)])
                    clipped[order[j[ok]]] = True
                n0 += blk.shape[0]
                f.write(blk)
    truth["clipped"] = clipped
    if truth_path is not None:
        write_csv(truth, truth_path, float_format="%.12g")
    return {
        "out": str(out_path),
        "truth": None if truth_path is None else str(truth_path),
        "fs_Hz": fs,
        "channels": setup.n_channels,
        "duration_s": truth.attrs["duration_s"],
        "n_drops": int(truth["sequence"].nunique()) if len(truth) else 0,
        "n_impacts": len(truth),
        "peak": peak,
        "n_modes": truth.attrs["n_modes"],
        "wave_speed_mps": setup.wave_speed_mps,
        "notes": truth.attrs["notes"],
    }
