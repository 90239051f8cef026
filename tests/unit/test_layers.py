"""The library's import layers: ``posetrack/config.py`` sits at the top, nothing below it
imports it, and the library never imports the command-line layer or click."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import posetrack

PACKAGE = Path(posetrack.__file__).resolve().parent
MODULES = sorted(PACKAGE.rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, module: str | None = None) -> set[str]:
    """Every module an ``import`` or ``from ... import`` in ``path`` names, as absolute
    dotted names (``from posetrack import config`` names ``posetrack.config``).

    ``module`` is the file's dotted name, for relative imports (default: its place under
    ``posetrack/``).
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    own = module if module is not None else _module_name(path)
    package = own if path.name == "__init__.py" else own.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            names.add(name)
            names.update(f"{name}.{alias.name}" for alias in node.names)
    return names


def _imports_config(names: set[str]) -> list[str]:
    return sorted(n for n in names if n == "posetrack.config" or n.startswith("posetrack.config."))


def test_the_walk_finds_the_modules_and_their_imports() -> None:
    assert PACKAGE / "config.py" in MODULES and len(MODULES) > 20
    assert "posetrack.database.store.PoseDatabase" in imported_modules(
        PACKAGE / "database" / "build.py"
    )
    # config.py itself imports the stages (and may: it is the top)
    assert "posetrack.database.build.DatabaseParams" in imported_modules(PACKAGE / "config.py")


@pytest.mark.parametrize(
    "text",
    [
        "import posetrack.config\n",
        "from posetrack.config import Config\n",
        "from posetrack import config\n",
        "from .. import config\n",
        "from ..config import load_config\n",
        "def f():\n    from posetrack.config import Config\n",
    ],
)
def test_every_spelling_of_the_import_is_caught(tmp_path: Path, text: str) -> None:
    path = tmp_path / "x.py"
    path.write_text(text)
    assert _imports_config(imported_modules(path, module="posetrack.database.x"))


def test_a_sibling_named_config_is_not_posetrack_config(tmp_path: Path) -> None:
    path = tmp_path / "x.py"
    path.write_text("from . import config\nfrom .config import X\n")
    assert not _imports_config(imported_modules(path, module="posetrack.database.x"))


@pytest.mark.parametrize(
    "path", [p for p in MODULES if p.name != "config.py" or p.parent != PACKAGE],
    ids=lambda p: str(p.relative_to(PACKAGE)),
)  # fmt: skip
def test_no_module_below_config_imports_it(path: Path) -> None:
    bad = _imports_config(imported_modules(path))
    assert not bad, (
        f"{path.relative_to(PACKAGE.parent)} imports {bad}: posetrack/config.py sits at the "
        "top, and stage functions take their own typed parameters"
    )


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_the_library_never_imports_click_or_the_cli(path: Path) -> None:
    bad = sorted(
        n for n in imported_modules(path) if n.split(".")[0] in ("click", "posetrack_cli", "cli")
    )
    assert not bad, f"{path.relative_to(PACKAGE.parent)} imports {bad}"
