"""numba's on-disk cache is dropped when a kernel's callee changes (model/_numba_stamp.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from model import _numba_stamp

ROOT = Path(__file__).resolve().parents[1]


def _package(tmp_path: Path, value: int) -> Path:
    """A package whose cached caller calls a cached callee in another file."""
    pkg = tmp_path / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text(
        "from model._numba_stamp import refresh_cache\n"
        "import os\n"
        "if os.environ.get('STAMP') == '1':\n"
        "    refresh_cache(__file__)\n"
    )
    callee = pkg / "callee.py"
    old = callee.stat() if callee.exists() else None
    callee.write_text(f"import numba\n\n@numba.njit(cache=True)\ndef f():\n    return {value}\n")
    if old is not None:  # a later mtime even on a coarse clock
        os.utime(callee, ns=(old.st_atime_ns, old.st_mtime_ns + 10**9))
    if (pkg / "caller.py").exists():
        return pkg  # the caller stays as it is, byte for byte and its mtime
    (pkg / "caller.py").write_text(
        textwrap.dedent(
            """\
            import numba
            from pkg.callee import f

            @numba.njit(cache=True)
            def g():
                return f()
            """
        )
    )
    return pkg


def _run(tmp_path: Path, *, stamp: bool) -> str:
    env = {
        **os.environ,
        "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}",
        "STAMP": "1" if stamp else "0",
    }
    env.pop("NUMBA_CACHE_DIR", None)
    code = "from pkg.caller import g; print(g())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_changed_callee_is_compiled_again(tmp_path):
    _package(tmp_path, 1)
    assert _run(tmp_path, stamp=False) == "1"
    _package(tmp_path, 2)  # only the callee's file changes, the caller's does not
    assert _run(tmp_path, stamp=False) == "1"  # numba's own rule: the stale callee
    assert _run(tmp_path, stamp=True) == "2"  # no stamp yet: the cache is dropped
    assert _run(tmp_path, stamp=True) == "2"  # the stamp recorded: the cache is used
    _package(tmp_path, 3)  # a change after the stamp was recorded
    assert _run(tmp_path, stamp=False) == "2"
    assert _run(tmp_path, stamp=True) == "3"


def test_refresh_removes_only_numba_files_and_only_on_a_change(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = tmp_path / "p"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("x = 1\n")
    cache = pkg / "__pycache__"
    for name in ("a.f-3.py311.nbi", "a.f-3.py311.1.nbc", "a.cpython-311.pyc"):
        (cache / name).write_bytes(b"x")
    assert _numba_stamp.refresh_cache(pkg / "__init__.py")  # no stamp yet: dropped
    assert sorted(p.name for p in cache.iterdir()) == [
        "a.cpython-311.pyc",
        _numba_stamp.STAMP_NAME,
    ]
    (cache / "a.f-3.py311.nbi").write_bytes(b"x")
    assert not _numba_stamp.refresh_cache(pkg / "__init__.py")  # unchanged: kept
    assert (cache / "a.f-3.py311.nbi").exists()
    (pkg / "a.py").write_text("x = 22\n")  # another size
    assert _numba_stamp.refresh_cache(pkg / "__init__.py")
    assert not (cache / "a.f-3.py311.nbi").exists()


def test_a_change_below_counts_and_a_read_only_tree_is_left_alone(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    lib, low = tmp_path / "lib", tmp_path / "low"
    for d in (lib, low):
        (d / "__pycache__").mkdir(parents=True)
        (d / "__init__.py").write_text("")
    _numba_stamp.refresh_cache(lib / "__init__.py", "low")
    (lib / "__pycache__" / "k.nbi").write_bytes(b"x")
    (low / "m.py").write_text("y = 1\n")  # a new source in the package below
    assert _numba_stamp.refresh_cache(lib / "__init__.py", "low")
    assert not (lib / "__pycache__" / "k.nbi").exists()
    # a folder it cannot write: no error (an installed, read-only package)
    assert not _numba_stamp.refresh_cache(tmp_path / "missing" / "__init__.py")


def test_under_numba_cache_dir_its_image_of_the_package_is_refreshed(tmp_path, monkeypatch):
    # numba then caches into NUMBA_CACHE_DIR/<folder>_<sha1 of the folder>, not __pycache__
    from numba.core.caching import _CacheLocator

    pkg, cache_root = tmp_path / "p", tmp_path / "cache"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache_root))
    image = cache_root / _CacheLocator.get_suitable_cache_subpath(str(pkg / "__init__.py"))
    image.mkdir(parents=True)
    (image / "k.nbi").write_bytes(b"x")
    assert _numba_stamp.refresh_cache(pkg / "__init__.py")
    assert not (image / "k.nbi").exists() and (image / _numba_stamp.STAMP_NAME).is_file()
    assert not (pkg / "__pycache__").exists()  # nothing written beside the sources
