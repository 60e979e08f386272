"""Type-check gelloforce with mypy on the installed tree (``[tool.mypy]`` in pyproject.toml).

Why the installed tree: as for the layer contract (``tools/check_layers.py``), the
subpackages of ``gelloforce`` live in the repository's top-level folders and setup.py
maps them, so mypy, which resolves ``gelloforce.control`` by walking folders, cannot
follow them in a checkout. This script installs the project as ``pip install .`` does,
without dependencies, into a temporary directory, runs mypy there, and reports every
error at its path in the checkout (``control/loop.py:12``, not the temporary copy's).

``control/`` and ``sim/``, the layers that run on the robot, are checked strictly (every
function typed, no implicit Any returns); the rest is checked with mypy's defaults.

Usage: ``python tools/check_types.py [--plant MODULE]``. ``--plant`` appends a type error
to the installed copy of MODULE before checking, to show that the check fails on one.
Exit code 0: no errors; 1: errors (listed).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from check_layers import install_tree  # noqa: E402 - a sibling script, not a package


def plant(target: Path, module: str) -> None:
    """Append an assignment of a str to an int-annotated name to the installed ``module``."""
    path = target.joinpath(*module.split(".")).with_suffix(".py")
    if not path.is_file():
        path = target.joinpath(*module.split("."), "__init__.py")
    path.write_text(path.read_text() + '\n_planted: int = "not an int"  # planted type error\n')


def to_checkout_paths(text: str) -> str:
    """``gelloforce/control/loop.py:12`` -> ``control/loop.py:12`` (the checkout's path)."""
    return re.sub(r"(?m)^gelloforce/(?=\w+/)", "", text)


def run_mypy(target: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "mypy",
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(target / ".mypy_cache"),
            "-p",
            "gelloforce",
        ],
        cwd=target,
        capture_output=True,
        text=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", help="MODULE to which a type error is added before checking")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gelloforce-types-") as tmp:
        target = Path(tmp)
        install_tree(target)
        if args.plant:
            plant(target, args.plant)
        done = run_mypy(target)
        print(to_checkout_paths(done.stdout).strip())
        if done.stderr.strip():
            print(done.stderr.strip(), file=sys.stderr)
        return 0 if done.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
