"""The import rule: dependencies point one way (model <- acoustics, model <- dsmc).

* ``model`` imports none of ``acoustics``, ``dsmc``, ``bouncelab``;
* ``dsmc`` imports none of ``acoustics``, ``bouncelab``;
* ``acoustics`` imports none of ``dsmc``, ``bouncelab``;
* nothing outside ``bouncelab/cli.py``, ``bouncelab/__main__.py`` and
  ``bouncelab/commands/`` imports ``bouncelab.cli`` or ``bouncelab.commands``.

Every ``.py`` file of the four packages is parsed (not imported) and every import is
checked, wherever it stands (module level or inside a function): ``import x``, ``from x
import y`` (``y`` may be a submodule: ``from bouncelab import cli``), relative imports
(resolved against the file's package) and ``importlib.import_module`` / ``import_module``
/ ``__import__`` with a literal name (an f-string by its literal prefix).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("model", "acoustics", "dsmc", "bouncelab")

# package -> the top-level packages it must not import
FORBIDDEN = {
    "model": ("acoustics", "dsmc", "bouncelab"),
    "dsmc": ("acoustics", "bouncelab"),
    "acoustics": ("dsmc", "bouncelab"),
}
CLI_MODULES = ("bouncelab.cli", "bouncelab.commands")  # only the CLI imports these
CLI_FILES = ("bouncelab/cli.py", "bouncelab/__main__.py", "bouncelab/commands/")
DYNAMIC = ("import_module", "__import__")  # importlib.import_module(...), __import__(...)


def _module_name(rel: Path) -> str:
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _literal_name(node) -> str | None:
    """The module name of a literal argument (an f-string: its literal prefix)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values:
        first = node.values[0]
        if isinstance(first, ast.Constant) and isinstance(first.value, str):
            return first.value.rstrip(".") or None
    return None


def imported_modules(source: str, module: str, *, is_package: bool) -> list[tuple[int, str]]:
    """``(line, module name)`` of every import in ``source`` (the text of ``module``).

    ``from a import b`` gives both ``a`` and ``a.b`` (``b`` may be a submodule).
    """
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                keep = len(parts) - (node.level - 1)
                base = ".".join(parts[: max(keep, 0)])
                name = f"{base}.{node.module}" if node.module and base else node.module or base
            else:
                name = node.module
            if not name:
                continue
            found.append((node.lineno, name))
            found += [(node.lineno, f"{name}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if called in DYNAMIC:
                name = _literal_name(node.args[0])
                if name is not None:
                    found.append((node.lineno, name))
    return found


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def find_violations(root: Path) -> list[str]:
    """``file:line: module imports name (rule)`` for every import against the rule."""
    problems = {}  # (file, line, rule) -> message: one line per import statement and rule
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = path.relative_to(root)
            module = _module_name(rel)
            source = path.read_text(encoding="utf-8")
            imports = imported_modules(source, module, is_package=path.name == "__init__.py")
            is_cli = any(rel.as_posix().startswith(f) for f in CLI_FILES)
            where = rel.as_posix()
            for line, name in imports:
                for bad in FORBIDDEN.get(pkg, ()):
                    if _within(name, bad):
                        problems.setdefault(
                            (where, line, bad), f"{where}:{line}: {pkg} imports {name}"
                        )
                for cli in CLI_MODULES:
                    if not is_cli and _within(name, cli):
                        problems.setdefault(
                            (where, line, cli),
                            f"{where}:{line}: {cli} imported outside the CLI modules",
                        )
    return sorted(problems.values())


def test_the_packages_keep_the_import_rule():
    """Every import in model/, acoustics/, dsmc/, bouncelab/ points the allowed way."""
    for pkg in PACKAGES:
        assert any((ROOT / pkg).rglob("*.py")), pkg  # the walk sees the real tree
    problems = find_violations(ROOT)
    assert not problems, "imports against the rule:\n" + "\n".join(problems)


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir(exist_ok=True)
        (tmp_path / pkg / "__init__.py").write_text("")
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path


@pytest.mark.parametrize(
    ("name", "text", "expected"),
    [
        ("model/a.py", "import acoustics.io\n", "model/a.py:1: model imports acoustics.io"),
        (
            "model/a.py",
            "def f():\n    from dsmc import kernel\n",
            "model/a.py:2: model imports dsmc",
        ),
        ("model/a.py", "from bouncelab.errors import X\n", "model/a.py:1: model imports bouncelab"),
        ("dsmc/a.py", "\nfrom acoustics import onset\n", "dsmc/a.py:2: dsmc imports acoustics"),
        (
            "acoustics/a.py",
            "from dsmc.laws import cor\n",
            "acoustics/a.py:1: acoustics imports dsmc",
        ),
        ("acoustics/a.py", "import bouncelab\n", "acoustics/a.py:1: acoustics imports bouncelab"),
        ("model/sub/a.py", "from ...dsmc import x\n", "model/sub/a.py:1: model imports dsmc"),
        (
            "model/a.py",
            "import importlib\nimportlib.import_module('acoustics.synth')\n",
            "model/a.py:2: model imports acoustics.synth",
        ),
        (
            "dsmc/a.py",
            "from importlib import import_module\nimport_module(f'bouncelab.{x}')\n",
            "dsmc/a.py:2: dsmc imports bouncelab",
        ),
        (
            "bouncelab/outputs.py",
            "from bouncelab import cli\n",
            "bouncelab/outputs.py:1: bouncelab.cli imported outside the CLI modules",
        ),
        (
            "bouncelab/_api/x.py",
            "from ..commands import fit\n",
            "bouncelab/_api/x.py:1: bouncelab.commands imported outside the CLI modules",
        ),
    ],
)
def test_the_checker_catches_a_violation(tmp_path, name, text, expected):
    """A synthetic tree with one import against the rule: the checker names file:line."""
    root = _tree(tmp_path, {name: text})
    problems = find_violations(root)
    assert any(p.startswith(expected) for p in problems), problems


def test_the_checker_accepts_allowed_imports(tmp_path):
    """Imports that follow the rule (and the CLI importing its commands) pass."""
    root = _tree(
        tmp_path,
        {
            "acoustics/a.py": "from model.errors import X\nfrom . import b\nfrom .b import c\n",
            "acoustics/b.py": "",
            "dsmc/a.py": "import model.cor\nimport numpy\n",
            "bouncelab/cli.py": "from importlib import import_module as im\n"
            "import importlib\nimportlib.import_module(f'bouncelab.commands.{c}')",
            "bouncelab/commands/x.py": "from bouncelab import cli\nimport acoustics, dsmc\n",
            "bouncelab/scene.py": "from acoustics import scene\nfrom model import scene\n",
        },
    )
    assert find_violations(root) == []
