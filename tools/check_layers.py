"""Check the layer contract (``[tool.importlinter]`` in pyproject.toml) on the checkout
and on the installed tree.

The subpackages of ``gelloforce`` live in the repository's top-level folders (``app/``,
``control/``, ...) and ``gelloforce/<layer>`` are committed relative links to them, so
import-linter reads the checkout as the package. This script also installs the project
the way ``pip install .`` does, without dependencies, into a temporary directory: it
checks that the wheel puts exactly one top-level package, ``gelloforce``, into
site-packages (with real folders, not links), and lints that tree too.

Usage: ``python tools/check_layers.py [--plant MODULE:IMPORTED]``. ``--plant`` adds one
import to the installed copy before checking (``gelloforce.control.loop:gelloforce.app``
makes the control layer import the app), to show that the check fails on a violation.
Exit code 0: contract kept; 1: broken or the tree is wrong.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def install_tree(target: Path) -> None:
    """``pip install --no-deps --target`` of this checkout: the wheel's own layout.

    setuptools builds in the checkout's ``build/`` and never removes what an earlier
    build left there, so a deleted module would still be installed (and checked):
    that folder goes first.
    """
    shutil.rmtree(ROOT / "build", ignore_errors=True)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(ROOT),
        ],
        check=True,
        cwd=target,
    )


def top_level_packages(target: Path) -> list[str]:
    """Importable names the install put at the top of ``target``."""
    names = []
    for path in target.iterdir():
        if path.name.endswith((".dist-info", ".egg-info")) or path.name in {"bin", "__pycache__"}:
            continue
        if (path / "__init__.py").is_file() or path.suffix == ".py":
            names.append(path.name.removesuffix(".py"))
    return sorted(names)


def plant(target: Path, spec: str) -> None:
    """Append ``import <imported>`` to the installed copy of ``module``."""
    module, _, imported = spec.partition(":")
    path = target.joinpath(*module.split(".")).with_suffix(".py")
    if not path.is_file():
        path = target.joinpath(*module.split("."), "__init__.py")
    path.write_text(path.read_text() + f"\nimport {imported}  # planted violation\n")


def lint(target: Path) -> subprocess.CompletedProcess[str]:
    """import-linter on ``target`` (run from ``target``: the checkout must not shadow it)."""
    code = "from importlinter.cli import lint_imports_command; lint_imports_command()"
    return subprocess.run(
        [sys.executable, "-c", code, str(ROOT / "pyproject.toml")],
        cwd=target,
        env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", help="MODULE:IMPORTED, an import to add before checking")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gelloforce-layers-") as tmp:
        target = Path(tmp)
        install_tree(target)
        tops = top_level_packages(target)
        if tops != ["gelloforce"]:
            print(f"the wheel installs {tops}, not exactly ['gelloforce']")
            return 1
        links = sorted(p.name for p in (target / "gelloforce").iterdir() if p.is_symlink())
        if links:
            print(f"the wheel installs links, not folders: {links}")
            return 1
        if args.plant:
            plant(target, args.plant)
        else:  # the checkout as it is (a planted import goes into the installed copy only)
            checkout = lint(ROOT)
            if checkout.returncode != 0:
                print("the checkout:", checkout.stdout.strip(), checkout.stderr.strip())
                return 1
        done = lint(target)
        print(done.stdout.split("Contracts\n---------", 1)[-1].strip() or done.stdout)
        if done.stderr.strip():
            print(done.stderr.strip(), file=sys.stderr)
        return 0 if done.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
