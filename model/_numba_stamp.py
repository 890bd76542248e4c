"""Numba's on-disk cache of a package, dropped when any source it may call has changed.

numba keys each cached function (``njit(cache=True)``) on the stamp (modification time
and size) of its *own* source file only. A kernel that calls a kernel of another file --
``acoustics.uncertainty``'s error kernel calls ``acoustics.refine._refine_kernel``,
``dsmc`` calls ``model.laplace`` -- keeps the compiled callee it was built with when only
the callee's file changes. In a git checkout with an editable install, a ``git pull``
that changes ``refine.py`` alone would leave the error stage running the old picker,
silently. So on import each package compares the stamps of all its sources and those of
the packages below it (``model/``) with the stamps recorded beside its cache, and if they
differ removes its cache files; numba compiles them again on first use.

Installed (non-editable) packages are not edited in place, and a new install writes every
file: nothing to do there, and a read-only install is left alone.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

STAMP_NAME = "bouncelab-numba-sources.txt"
_CACHE_SUFFIXES = (".nbi", ".nbc")


def _sources(folder: Path) -> list[Path]:
    """Every ``*.py`` under ``folder`` (not in ``__pycache__``), sorted."""
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def sources_stamp(sources: dict[Path, list[Path]]) -> str:
    """sha256 of the (path, mtime_ns, size) of the files of each folder in ``sources``."""
    h = hashlib.sha256()
    for folder, files in sources.items():
        for p in files:
            with contextlib.suppress(OSError):
                st = p.stat()
                rel = p.relative_to(folder.parent)
                h.update(f"{rel}\0{st.st_mtime_ns}\0{st.st_size}\n".encode())
    return h.hexdigest()


def _cache_dirs(files: list[Path]) -> list[Path]:
    """Where numba keeps the cache of the kernels in ``files``: the ``__pycache__``
    folders beside them, or their images under ``NUMBA_CACHE_DIR`` when that is set."""
    trees = sorted({p.parent for p in files})
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    if cache_dir:  # as numba reads it when it is imported in this process
        try:
            from numba.core.caching import _CacheLocator
        except ImportError:  # pragma: no cover - numba's layout changed
            return []
        sub = _CacheLocator.get_suitable_cache_subpath
        return [Path(cache_dir) / sub(str(t / "x.py")) for t in trees]
    return [t / "__pycache__" for t in trees]


def refresh_cache(init_file: str | os.PathLike, *below: str) -> bool:
    """Drop the numba cache of the package of ``init_file`` if a source changed.

    Parameters
    ----------
    init_file : path
        The package's ``__init__.py`` (its ``__file__``).
    *below : str
        Names of sibling packages whose kernels it calls (``"model"``).

    Returns
    -------
    bool
        True if cache files were removed (the stamp differed or was absent).
    """
    package = Path(os.path.abspath(init_file)).parent
    sources = {f: _sources(f) for f in (package, *(package.parent / name for name in below))}
    stamp = sources_stamp(sources)
    dirs = _cache_dirs(sources[package])
    if not dirs:
        return False
    stamp_file = dirs[0] / STAMP_NAME
    with contextlib.suppress(OSError):
        if stamp_file.read_text() == stamp:
            return False
    removed = False
    for d in dirs:
        with contextlib.suppress(OSError):
            for p in d.iterdir():
                if p.suffix in _CACHE_SUFFIXES:
                    with contextlib.suppress(OSError):
                        p.unlink()
                        removed = True
    try:
        dirs[0].mkdir(parents=True, exist_ok=True)
        tmp = stamp_file.with_name(f".{STAMP_NAME}.{os.getpid()}")
        tmp.write_text(stamp)
        os.replace(tmp, stamp_file)
    except OSError:  # a read-only install: numba caches elsewhere or not at all
        pass
    return removed
