"""The error types, re-exported for the command-line tool and for users.

They are defined once, in :mod:`model.errors`, at the bottom of the dependency graph
(the libraries raise them without importing the CLI package).
"""

from model.errors import (
    AudioError,
    BounceLabError,
    FitError,
    OutputError,
    ParameterError,
    ResourceError,
    SceneError,
)

__all__ = [
    "AudioError",
    "BounceLabError",
    "FitError",
    "OutputError",
    "ParameterError",
    "ResourceError",
    "SceneError",
]
