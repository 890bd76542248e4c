"""Atomic output files: a run that is interrupted leaves no half-written file.

Every file bouncelab writes goes through :func:`atomic_path` (from :mod:`model.atomic`,
shared with the libraries): the content is written to a temporary file in the
destination directory and moved into place with :func:`os.replace` only when it is
complete. An :class:`OutputPlan` moves all the outputs of a run into place together.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from model.atomic import atomic_path as atomic_path  # re-exported: bouncelab.outputs.atomic_path
from model.atomic import current_umask
from model.atomic import target as _target
from model.atomic import write_csv as write_csv  # re-exported


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_or_none(obj):
    """Replace non-finite floats (NaN, inf) by None, recursively: JSON has no NaN."""
    if isinstance(obj, float | np.floating):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite_or_none(obj.tolist())
    return obj


def to_json(obj, *, indent: int | None = 2) -> str:
    """JSON text of ``obj``: numpy scalars and arrays become numbers and lists, NaN/inf null."""
    return json.dumps(_finite_or_none(obj), default=_json_default, indent=indent, allow_nan=False)


def write_json(obj, path: str | os.PathLike, *, plan: OutputPlan | None = None) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (or into ``plan``'s temporary)."""
    text = to_json(obj) + "\n"
    with _target(path, plan) as tmp:
        tmp.write_text(text)


def write_text(text: str, path: str | os.PathLike, *, plan: OutputPlan | None = None) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (or into ``plan``'s temporary)."""
    with _target(path, plan) as tmp:
        tmp.write_text(text, encoding="utf-8")


def save_figure(fig, path: str | os.PathLike, *, plan: OutputPlan | None = None, **kwargs) -> None:
    """Save a matplotlib Figure to ``path`` atomically and close it."""
    import matplotlib.pyplot as plt

    kwargs.setdefault("dpi", 120)
    fmt = Path(path).suffix.lstrip(".") or "png"
    try:
        with _target(path, plan) as tmp:
            fig.savefig(tmp, format=fmt, **kwargs)
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- output plans
_TMP_EXTRA = 24  # characters mkstemp's ".NAME.xxxxxxxx.part" adds to a file name


def _limit(path: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(path, name))
    except (OSError, ValueError):
        return default


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def plot_formats() -> frozenset[str]:
    """File extensions (without dot) matplotlib can write (``png``, ``pdf``, ``svg``...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return frozenset(FigureCanvasBase.get_supported_filetypes())


def _same_file(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


class OutputPlan:
    """Every output of one run, checked before the work starts and moved into place together.

    ``add`` each output (with the option that names it), ``check`` (or enter the
    ``with`` block), write each one to ``tmp(path)``; leaving the block without an
    exception moves all of them onto their names with :func:`os.replace`, an exception
    (including KeyboardInterrupt and the SIGTERM the CLI turns into one) removes every
    temporary and every folder the plan created, so a failed run changes nothing.

    The checks (:class:`bouncelab.errors.OutputError`, naming the option): no output is
    one of ``inputs`` or another output (resolved paths and inodes, so hard and symbolic
    links count); an output is not an existing folder; its nearest existing ancestor is
    a folder we may write into (a missing folder is created when the first temporary is
    made); the name is within the file system's NAME_MAX and PATH_MAX; the extension is
    one of ``formats`` (``"plot"``: what matplotlib can write); with ``size_bytes`` the
    file fits on the free disk.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputPlan(inputs=[]) as plan:
    ...     p = plan.add(d / "a.txt", option="--out")
    ...     _ = plan.tmp(p).write_text("hello")
    >>> (d / "a.txt").read_text()
    'hello'
    """

    def __init__(self, *, inputs=()):
        self.inputs = [Path(p) for p in inputs if p is not None]
        self.outputs: list[tuple[Path, dict]] = []
        self._tmp: dict[Path, Path] = {}
        self._made_dirs: list[Path] = []
        self.checked = False

    def add(self, path, *, option: str, formats=None, size_bytes: int = 0) -> Path:
        """Register an output; returns it as a :class:`~pathlib.Path` (None stays None)."""
        if path is None:
            return None
        path = Path(path)
        self.outputs.append((path, {"option": option, "formats": formats, "size": int(size_bytes)}))
        self.checked = False
        return path

    def spec(self, path) -> dict:
        """The registered entry of ``path`` (``option``, ``formats``, ``size`` in bytes)."""
        for p, spec in self.outputs:
            if p == Path(path):
                return spec
        raise KeyError(f"{path} is not an output of this plan")

    def _fail(self, path: Path, option: str, why: str):
        from bouncelab.errors import OutputError

        raise OutputError(f"{option} {path}: {why}")

    def check(self) -> OutputPlan:
        """Check every registered output (see the class docstring); returns ``self``."""
        seen: list[tuple[Path, str]] = []
        disk: dict[Path, int] = {}
        for path, spec in self.outputs:
            opt = spec["option"]
            if not path.name or path.name in (".", ".."):
                self._fail(path, opt, "is not a file name")
            anc = _existing_ancestor(path.parent if str(path.parent) else Path("."))
            name_max = _limit(anc, "PC_NAME_MAX", 255)
            path_max = _limit(anc, "PC_PATH_MAX", 4096)
            too_long = [
                part for part in path.parts if len(os.fsencode(part)) > name_max and part != "/"
            ]
            if too_long:
                self._fail(
                    path,
                    opt,
                    f"a name of {len(os.fsencode(too_long[0]))} bytes is longer than "
                    f"the file system's limit of {name_max} (NAME_MAX)",
                )
            if len(os.fsencode(os.path.abspath(path))) >= path_max:
                self._fail(path, opt, f"the path is longer than the limit of {path_max} (PATH_MAX)")
            fmts = spec["formats"]
            if fmts is not None:
                allowed = plot_formats() if fmts == "plot" else frozenset(fmts)
                ext = path.suffix.lower().lstrip(".")
                if ext not in allowed:
                    self._fail(
                        path,
                        opt,
                        f"unknown format {path.suffix or '(no extension)'!r}; use one of "
                        + ", ".join(f".{e}" for e in sorted(allowed)),
                    )
            if path.is_dir():
                self._fail(path, opt, "is a folder; give a file name")
            if not anc.is_dir():
                self._fail(path, opt, f"{anc} is not a folder")
            if not os.access(anc, os.W_OK | os.X_OK):
                self._fail(path, opt, f"cannot write into {anc} (permission denied)")
            for inp in self.inputs:
                if _same_file(path, inp):
                    self._fail(path, opt, f"is the input {inp}; writing it would destroy the input")
            for other, other_opt in seen:
                if _same_file(path, other):
                    self._fail(
                        path,
                        opt,
                        f"is also the output of {other_opt}; give two different names",
                    )
            seen.append((path, opt))
            if spec["size"]:
                disk[anc] = disk.get(anc, 0) + spec["size"]
        for anc, need in disk.items():
            free = shutil.disk_usage(anc).free
            if need > 0.95 * free:
                from bouncelab.errors import ResourceError

                raise ResourceError(
                    f"the outputs would need ~{_human(need)} but {anc} has {_human(free)} "
                    "free; free disk space or make the run smaller"
                )
        self.checked = True
        return self

    def tmp(self, path) -> Path:
        """The temporary file to write ``path``'s content into (created empty, private)."""
        path = Path(path)
        self.spec(path)
        if not self.checked:
            self.check()
        if path in self._tmp:
            return self._tmp[path]
        # writers that are atomic themselves add a second temporary name beside this one
        short = len(os.fsencode(path.name)) + 2 * _TMP_EXTRA > 255
        name = "bouncelab" if short else path.name
        # Other processes may create (or, aborting, remove) the same folders meanwhile
        # (the workers of an archive run share ``.tables/``): a folder that appears
        # between the check and the mkdir is not an error and is not ours to remove,
        # and one removed before mkstemp is made again.
        for attempt in range(3):
            self._make_parents(path.parent)
            try:
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{name}.", suffix=".part" + path.suffix, dir=path.parent
                )
                break
            except FileNotFoundError:
                if attempt == 2:
                    raise
        os.close(fd)
        self._tmp[path] = Path(tmp)
        return self._tmp[path]

    def _make_parents(self, folder: Path) -> None:
        """Create ``folder`` and its missing ancestors; remember those this plan made."""
        missing = []
        p = folder
        while not p.exists():
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            try:
                d.mkdir()
            except FileExistsError:
                if not d.is_dir():
                    raise
                continue  # made by another process meanwhile: theirs, not ours
            self._made_dirs.append(d)

    def commit(self) -> None:
        """Move every written temporary onto its name (outputs never written are skipped)."""
        mode = 0o666 & ~current_umask()
        for tmp in self._tmp.values():
            os.chmod(tmp, mode)
        for path, tmp in list(self._tmp.items()):
            os.replace(tmp, path)
            del self._tmp[path]
        self._made_dirs.clear()

    def abort(self) -> None:
        """Remove every temporary and every folder the plan created."""
        for tmp in self._tmp.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
        self._tmp.clear()
        for d in reversed(self._made_dirs):
            with contextlib.suppress(OSError):
                d.rmdir()
        self._made_dirs.clear()

    def __enter__(self) -> OutputPlan:
        if not self.checked:
            self.check()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.abort()
                raise
        else:
            self.abort()
        return False


def _human(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover
