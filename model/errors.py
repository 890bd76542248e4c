"""Error types of every bouncelab library, at the bottom of the house.

``model``, ``acoustics`` and ``dsmc`` raise these; every error a user can cause derives
from :class:`BounceLabError`, which the command-line tool turns into one line on stderr
and a non-zero exit status. This module imports nothing, so that each library can use it
without depending on another (``model`` <- ``acoustics``, ``model`` <- ``dsmc``).
"""


class BounceLabError(Exception):
    """Base class of all errors a user can cause (bad input, bad parameters)."""


class ParameterError(BounceLabError, ValueError):
    """A parameter is missing, of the wrong type or outside its physical range."""


class AudioError(BounceLabError):
    """A recording cannot be read or does not contain usable audio."""


class SceneError(ParameterError):
    """A scene file (TOML) is malformed: unknown key, wrong type, value out of range."""


class FitError(BounceLabError):
    """A statistical fit cannot be carried out on the data given."""


class OutputError(BounceLabError):
    """An output cannot be written where asked (collides with an input or another output,
    parent not a writable folder, name too long, unknown format, disk full...)."""


class ResourceError(BounceLabError):
    """A run would need more memory, disk or time than is available or allowed."""
