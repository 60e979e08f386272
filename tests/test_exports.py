"""Every name a module promises in ``__all__`` resolves, lazy exports (PEP 562) included.

A lazy export is a string naming a module: nothing checks it until someone asks for the
name, and a stale path (a module renamed since) fails only then, in a user's hands.
Each case runs in a fresh interpreter, so one module's imports cannot hide another's
missing ones.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCE_DIRS = ("app", "control", "episode", "learning", "sim", "studies")


def _modules_with_all() -> list[str]:
    found = []
    for folder in SOURCE_DIRS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "__all__" not in path.read_text(encoding="utf-8"):
                continue
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found.append(".".join(("gelloforce", *parts)))
    return found


MODULES = _modules_with_all()


def test_the_packages_with_lazy_exports_are_found() -> None:
    assert "gelloforce.studies" in MODULES and "gelloforce.episode" in MODULES


@pytest.mark.parametrize("module", MODULES)
def test_every_promised_name_resolves(module: str, tmp_path: Path) -> None:
    script = (
        "import importlib, sys\n"
        f"m = importlib.import_module({module!r})\n"
        "missing = [n for n in m.__all__ if not hasattr(m, n)]\n"
        "sys.exit('missing: ' + ', '.join(missing) if missing else 0)\n"
    )
    env_python = sys.executable
    done = subprocess.run(
        # Outside the checkout, so the top-level folders are not importable by their own
        # names: a lazy export naming "studies.db" fails here as it does installed.
        [env_python, "-I", "-c", script],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=240,
    )
    assert done.returncode == 0, f"{module}: {done.stderr.strip()[-2000:]}"


def test_the_lazy_exports_are_declared_for_the_type_checker_too():
    """studies/__init__.py names each lazy export twice: in ``_EXPORTS`` (what runs) and in
    its ``TYPE_CHECKING`` imports (what mypy and an IDE read); both must agree, or a
    ``from gelloforce.studies import X`` is silently Any to the type checker."""
    import ast

    import gelloforce.studies as studies

    tree = ast.parse(Path(studies.__file__).read_text())
    declared: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                for alias in imp.names:
                    assert alias.asname == alias.name  # an explicit re-export
                    declared[alias.name] = imp.module or ""
    assert declared == studies._EXPORTS
