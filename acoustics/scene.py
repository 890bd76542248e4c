"""The scene sections the measurement reads, declared and validated here.

:func:`acoustics.synth.synthesise_scene` and :mod:`acoustics.budget` read ``[plate]``,
``[recording]``, ``[noise]`` and ``[drops]`` (and, through :mod:`model.simulate`, the
model's sections of :mod:`model.scene`). They are declared in :data:`SECTIONS` with their
type, physical range and default (the machinery is :mod:`model.schema`). Cross-key rules
(list lengths, sensor inside the plate, FLAC subtypes, ``[drops] count`` against ``[drop]
count``) are checked by :func:`acoustics.synth.check_measurement_scene`.
"""

from __future__ import annotations

from typing import Any

from model.schema import Key, positive, validate_sections

__all__ = ["SECTIONS", "validate_measurement_sections"]

# Section name -> {key: Key}. Keys are added here (and only here) as features grow.
SECTIONS: dict[str, dict[str, Key]] = {
    "plate": {
        "length_x_m": positive(0.30, "plate side along x", hi=100.0),
        "length_y_m": positive(0.30, "plate side along y", hi=100.0),
        "thickness_m": positive(0.005, "plate thickness h", hi=1.0),
        "youngs_modulus_Pa": positive(
            None, "plate E (default [material] plate_youngs_modulus_Pa, else steel 200 GPa)"
        ),
        "poisson_ratio": Key(
            "float",
            None,
            lo=-1.0,
            hi=0.5,
            hi_open=True,
            doc="plate nu (default [material] plate_poisson_ratio, else 0.29)",
        ),
        "density_kgpm3": positive(None, "plate density (default steel 7850)", hi=1e5),
        "loss_factor": Key(
            "float",
            0.005,
            lo=0.0,
            lo_open=True,
            hi=1.0,
            doc="modal loss factor eta: amplitude decay time T = 2/(eta*omega)",
        ),
        "frequencies_Hz": Key(
            "floats",
            None,
            lo=0.0,
            lo_open=True,
            doc="explicit modal frequencies (else Kirchhoff modes of the plate)",
        ),
        "decay_times_s": Key(
            "floats",
            None,
            lo=0.0,
            lo_open=True,
            doc="amplitude e-folding times of the explicit modes (else from loss_factor)",
        ),
        "mode_amplitudes": Key(
            "floats", None, doc="sensor strain per unit impulse of the explicit modes, 1/(N s)"
        ),
        "max_modes": Key("int", 100, lo=1, hi=5000, doc="keep at most this many (lowest) modes"),
        "frequency_jitter": Key(
            "float",
            0.01,
            lo=0.0,
            hi=0.2,
            doc="relative detuning of the Kirchhoff modes (a real plate; "
            "0 = ideal plate, which refocuses impacts)",
        ),
        "sensor_x_m": Key(
            "floats",
            [0.0354],
            lo=0.0,
            doc="sensor x (one per sensor channel; default 5 cm from the corner)",
        ),
        "sensor_y_m": Key(
            "floats",
            [0.0354],
            lo=0.0,
            doc="sensor y (one per sensor channel; default 5 cm from the corner)",
        ),
        "drop_x_m": Key("float", None, lo=0.0, doc="release point x (default: plate centre)"),
        "drop_y_m": Key("float", None, lo=0.0, doc="release point y (default: plate centre)"),
        "wave_speed_mps": positive(
            None,
            "flexural wave speed for the travel delay "
            "(default: from the plate at reference_frequency_Hz)",
            hi=1e5,
        ),
        "reference_frequency_Hz": positive(
            5000.0, "frequency at which the flexural phase speed is evaluated", hi=1e6
        ),
        "field": Key(
            "str",
            "coherent",
            choices=("coherent", "modal"),
            doc="wave field at the sensor: 'coherent' (direct arrival at d/c, every "
            "mode starting in phase: sharp onset) or 'modal' (signed modal sum "
            "delayed by d/c; acoustics.synth)",
        ),
    },
    "recording": {
        "sample_rate_Hz": Key("int", 48000, lo=8000, hi=768000),
        "subtype": Key("str", "PCM_16", choices=("PCM_16", "PCM_24", "PCM_32", "FLOAT")),
        "format": Key("str", "WAV", choices=("WAV", "FLAC")),
        "channels": Key(
            "int",
            1,
            lo=1,
            hi=64,
            doc="channel c records sensor c; channels beyond the sensors are noise only",
        ),
        "gain": positive(3e4, "full-scale units per unit bending strain at the sensor", hi=1e15),
        "clip_level": Key(
            "float",
            None,
            lo=0.0,
            lo_open=True,
            hi=1.0,
            doc="saturate at +-clip_level (full scale); absent: exceeding 1 is an error",
        ),
    },
    "noise": {
        "white_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="white noise RMS (full scale)"),
        "pink_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="1/f noise RMS"),
        "brown_rms": Key("float", 0.0, lo=0.0, hi=1.0, doc="1/f^2 (above 10 Hz) noise RMS"),
        "hum_Hz": Key("float", 50.0, lo=1.0, hi=1000.0, doc="mains frequency"),
        "hum_amplitude": Key("float", 0.0, lo=0.0, hi=1.0, doc="amplitude of the fundamental"),
        "hum_harmonics": Key("int", 3, lo=1, hi=50, doc="harmonics k = 1..n, amplitude / k"),
        "dc_offset": Key("float", 0.0, lo=-1.0, hi=1.0),
    },
    "drops": {
        "count": Key(
            "int",
            None,
            lo=1,
            hi=1e6,
            doc="number of drops recorded (sets [drop] count; must agree if both given)",
        ),
        "lead_in_s": Key("float", 0.05, lo=0.0, hi=3600.0, doc="recording start to first release"),
        "pause_s": Key(
            "float",
            1.0,
            lo=0.0,
            hi=3600.0,
            doc="last impact of a drop to the next release (fan, pick-up)",
        ),
        "tail_s": Key("float", 0.3, lo=0.0, hi=3600.0, doc="last impact to end of recording"),
        "pickup_noise_rms": Key(
            "float", 0.0, lo=0.0, hi=1.0, doc="RMS of the robot/fan noise burst in each pause"
        ),
        "pickup_duration_s": positive(0.4, "length of the burst", hi=3600.0),
        "pickup_cutoff_Hz": positive(2000.0, "corner of the burst's low-pass spectrum", hi=1e6),
    },
}


def validate_measurement_sections(raw: dict) -> dict[str, dict[str, Any]]:
    """Check a document of the measurement sections only (:data:`SECTIONS`); fill defaults.

    ``validate_measurement_sections({"plate": {}})["plate"]`` is the default plate.

    Raises
    ------
    SceneError
        Naming the section and key.
    """
    return validate_sections(raw, SECTIONS)
