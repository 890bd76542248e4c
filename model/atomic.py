"""Atomic output files: a run that is interrupted leaves no half-written file.

At the bottom of the house (it imports nothing of bouncelab), so that a library that
writes a file (:func:`acoustics.synth.synthesise_scene`, :mod:`acoustics.report`) and
the command line (:mod:`bouncelab.outputs`, which adds output plans, JSON and figures)
share one implementation: the content is written to a temporary file in the
destination directory and moved into place with :func:`os.replace` only when it is
complete.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "current_umask", "target", "write_csv"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` on success.

    On any exception (including KeyboardInterrupt) the temporary file is removed
    and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=".part" + path.suffix, dir=path.parent
    )
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        # mkstemp makes the file private (0600); give it the usual permissions
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def current_umask() -> int:
    """The process umask, read without changing it."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def target(path, plan=None) -> Iterator[Path]:
    """The file to write ``path``'s content into: ``plan.tmp(path)``, or an :func:`atomic_path`.

    ``plan`` is an object with a ``tmp(path)`` method (``bouncelab.outputs.OutputPlan``,
    which moves all its temporaries into place together), or None.
    """
    if plan is None:
        with atomic_path(path) as tmp:
            yield tmp
    else:
        yield plan.tmp(path)


def write_csv(df, path: str | os.PathLike, *, plan=None, **kwargs) -> None:
    """Write a pandas DataFrame as CSV to ``path`` atomically (no index column).

    ``plan``: see :func:`target`; ``kwargs`` go to :meth:`pandas.DataFrame.to_csv`.
    """
    kwargs.setdefault("index", False)
    with target(path, plan) as tmp:
        df.to_csv(tmp, **kwargs)
