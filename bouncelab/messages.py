"""How the command line tells a library's error: one line, in the words of its flags.

The libraries (``model``, ``acoustics``, ``dsmc``) speak of their own parameters. A
message that names one to say how to fix the problem writes it in backticks, as Python
(``... analyse the part present with `allow_truncated=True```, ``... give `tau_max```).
:func:`flag_words` turns those into the flags of the command that shows the message,
from one table per command (:data:`FLAGS`): ``--allow-truncated``, ``--until-tau``. A
backticked word not in the command's table is left as it is.

:func:`one_line` and :func:`environment_error` are the CLI's one-line renderings of any
error; they live here (not in :mod:`bouncelab.cli`) so that the archive runner
(:mod:`bouncelab.archive`) can use them without importing the command line.
"""

from __future__ import annotations

import re

__all__ = ["FLAGS", "flag_words", "one_line", "environment_error"]

#: command -> {what a library message writes in backticks: what the command shows}
FLAGS: dict[str, dict[str, str]] = {
    "analyse": {
        "allow_truncated=True": "--allow-truncated",  # acoustics.pipeline
        # acoustics.speed.SpeedModel
        "ball_mass_kg": "--ball-mass",
        "ball_radius_m": "--ball-radius",
        "air_density_kgpm3": "--air-density",
        "air_viscosity_Pas": "--air-viscosity",
        "drag_coefficient": "--drag-coefficient",
        "ball_mass_err_kg": "--ball-mass-err",
        "ball_radius_err_m": "--ball-radius-err",
    },
    "fit": {  # the flag --extrapolate is cool's
        "bins": "--bins",  # model.calibrate, bouncelab._api.fit
        "min_samples": "--min-samples",
        "dV_mps": "--dV",
        "n_boot": "--n-boot",
        "keep_flagged": "--keep-flagged",
        # the calibration's extrapolation warnings speak of the cooling run
        "dsmc.cooling.run_cooling": "`bouncelab cool`",
        'extrapolation.mode="clamp"': "--extrapolate clamp",
    },
    "cool": {
        "tau_max": "--until-tau",  # dsmc.cooling
        # dsmc.compare
        "cor": "--cor",
        "extrapolate": "--extrapolate",
        "n_particles": "--particles",
        "decades": "--decades",
        "until_T": "--until",
        "until_tau": "--until-tau",
        "window_decades": "--window",
        "kernel": "--kernel",
        "threads": "--threads",
    },
}

_BACKTICKED = re.compile(r"`([^`\n]+)`")


def flag_words(message: str, command: str) -> str:
    """``message`` with each backticked parameter of ``command``'s table put as its flag.

    >>> flag_words("give `tau_max`", "cool")
    'give --until-tau'
    >>> flag_words("give `tau_max`", "fit")  # not a parameter fit shows as a flag
    'give `tau_max`'
    """
    table = FLAGS.get(command, {})
    return _BACKTICKED.sub(lambda m: table.get(m.group(1), m.group(0)), message)


def one_line(exc) -> str:
    """The message of ``exc`` on one line (a multi-line message joined with "; ")."""
    return "; ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def environment_error(exc: BaseException) -> str | None:
    """One line for an error of the environment (OSError, libsndfile, memory), else None."""
    if isinstance(exc, MemoryError):
        return "out of memory; make the run smaller"
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else ""
        why = exc.strerror or str(exc) or type(exc).__name__
        return f"{where}: {why}" if where else why
    if type(exc).__name__ in ("LibsndfileError", "SoundFileRuntimeError", "SoundFileError"):
        return f"audio file system error ({exc}); check free disk space and permissions"
    return None
