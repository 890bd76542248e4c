"""bouncelab: the coefficient of restitution from the sound of a bouncing ball.

``import bouncelab`` is the Python API: :func:`analyse`, :func:`simulate`,
:func:`synth`, :func:`fit`, :func:`budget` and :func:`cool` do what the six commands of
the ``bouncelab`` tool do, and return result objects instead of writing files. The
libraries underneath are ``model`` (one impact and its statistics), ``acoustics``
(recordings: read, detect, synthesise, measure) and ``dsmc`` (many particles cooling);
this package glues them (the API, the command-line tool, the scene files, the archive
runner :mod:`bouncelab.archive`).

The names are loaded on first use, so that ``import bouncelab`` (and the command-line
tool's start-up) stays fast.
"""

from importlib import import_module

__version__ = "0.1.0"

#: every public API name -> the module ``bouncelab._api.<module>`` that defines it. Add a
#: line here for each new public name (functions, result and settings types).
_EXPORTS = {
    "analyse": "analyse",
    "AnalysisResult": "analyse",
    "DetectorSettings": "analyse",
    "SpeedModel": "analyse",
    "TimingErrors": "analyse",
    "simulate": "simulate",
    "SimulationResult": "simulate",
    "synth": "synth",
    "SynthResult": "synth",
    "fit": "fit",
    "FitResult": "fit",
    "budget": "budget",
    "BudgetResult": "budget",
    "cool": "cool",
    "CoolingResult": "cool",
    "CoolingSettings": "cool",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:  # also lets ``from bouncelab import <submodule>`` fall back
        raise AttributeError(f"module 'bouncelab' has no attribute {name!r}")
    value = getattr(import_module(f"bouncelab._api.{module}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
