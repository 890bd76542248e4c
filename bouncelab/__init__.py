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

import importlib.util
import re
import sys
from importlib import import_module
from pathlib import Path

__version__ = "0.1.0"

#: the libraries bouncelab is made of, installed beside this package
LIBRARIES = ("model", "acoustics", "dsmc")


def _check_libraries() -> None:
    """Refuse a ``model.py`` (``acoustics.py``, ``dsmc.py``, or such a package) that shadows
    one of bouncelab's libraries, with one ImportError naming the file and what to do.

    Each library must be found (already imported, or by the import system without
    importing it) in the folder that holds this package: a file of the same name earlier
    on ``sys.path`` (a notebook's working folder comes first) would otherwise be imported
    inside bouncelab and break it with an unrelated error far from the cause.
    """
    home = Path(__file__).resolve().parent.parent
    for name in LIBRARIES:
        module = sys.modules.get(name)
        spec = getattr(module, "__spec__", None) if module is not None else None
        if spec is None:
            spec = importlib.util.find_spec(name)
        origin = getattr(spec, "origin", None) if spec is not None else None
        if origin is None:
            raise ImportError(
                f"bouncelab: its library {name!r} is missing (expected {home / name}); "
                "reinstall bouncelab"
            )
        found = Path(origin).resolve()
        where = found.parent.parent if found.name == "__init__.py" else found.parent
        if where != home:
            raise ImportError(
                f"bouncelab: {found} shadows bouncelab's library {name!r} (expected "
                f"{home / name}); rename that file (or folder), or work in another folder, "
                f"so that `import {name}` finds bouncelab's"
            )


def _started_as_the_tool() -> bool:
    """Whether this import is the start of the command-line tool: ``python -m bouncelab``
    (runpy imports this package before ``__main__``; meanwhile ``sys.argv[0]`` is
    ``"-m"``) or the ``bouncelab`` console script (whose first line imports
    ``bouncelab.cli``, before it strips ``.exe`` / ``-script.py`` from ``sys.argv[0]``)."""
    argv0 = sys.argv[0] if sys.argv else ""
    if argv0 == "-m":
        args = list(getattr(sys, "orig_argv", ()))
        for i, arg in enumerate(args):
            if arg.startswith("-m"):
                name = arg[2:] or (args[i + 1] if i + 1 < len(args) else "")
                return name.split(".")[0] == "bouncelab"
        return False
    return re.sub(r"(-script\.pyw?|\.exe)?$", "", Path(argv0).name) == "bouncelab"


try:
    _check_libraries()
except ImportError as exc:
    if not _started_as_the_tool():
        raise
    # the CLI's error handler does not exist yet: its one line and exit 2 (bad input)
    print(exc, file=sys.stderr)  # the message starts with "bouncelab: "
    raise SystemExit(2) from None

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
