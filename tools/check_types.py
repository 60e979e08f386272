"""Type-check gelloforce with mypy from the checkout (``[tool.mypy]`` in pyproject.toml).

``gelloforce/<layer>`` are committed relative links to the top-level folders, so mypy
(like pyright, an IDE or ``python -m gelloforce``) reads the checkout as the package it
installs as: ``mypy -p gelloforce`` from the repository root, nothing installed first.
Every package is checked strictly (every function typed, no untyped calls, generics
spelled out); missing imports are ignored only for the third-party modules listed in
pyproject.toml, never for gelloforce's own, so a typo in an import of ours fails.

Errors are reported at their checkout paths (``control/loop.py:12``, not
``gelloforce/control/loop.py``). After the check the script prints how many lines use
``Any`` per thousand lines of the package (issue 29's figure, tracked in CI).

``--plant MODULE`` (repeatable) or ``--plant-each`` adds a type error to a module, or to
one module of every package, without touching the checkout (mypy's ``--shadow-file``
reads a planted copy in its place), to show that the check fails on one.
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

#: The packages of gelloforce (the repository's top-level folders).
PACKAGES = ("app", "control", "sim", "learning", "studies", "episode", "frontend")

#: One module per package that few others import, for ``--plant-each`` (a planted error
#: there re-checks little beyond it, so the incremental cache keeps the run short).
PLANT_EACH = (
    "gelloforce.app.commands.figure",
    "gelloforce.control.doctor",
    "gelloforce.sim.camera_coverage",
    "gelloforce.learning.backends.eta",
    "gelloforce.studies.report",
    "gelloforce.episode.synthetic",
    "gelloforce.frontend",
)

PLANTED = '\n\ndef _planted_type_error() -> None:\n    value: int = "not an int"  # planted\n'

_ANY = re.compile(r"\bAny\b")


def module_path(module: str) -> Path:
    """``gelloforce.control.loop`` -> ``gelloforce/control/loop.py`` (or its __init__)."""
    path = Path(*module.split(".")).with_suffix(".py")
    if not (ROOT / path).is_file():
        path = Path(*module.split("."), "__init__.py")
    if not (ROOT / path).is_file():
        raise SystemExit(f"no module {module} in the checkout")
    return path


def to_checkout_paths(text: str) -> str:
    """``gelloforce/control/loop.py:12`` -> ``control/loop.py:12`` (the checkout's path)."""
    return re.sub(r"(?m)^gelloforce/(?=\w+/)", "", text)


def run_mypy(shadows: list[tuple[Path, Path]]) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")]
    for source, shadow in shadows:
        command += ["--shadow-file", str(source), str(shadow)]
    return subprocess.run([*command, "-p", "gelloforce"], cwd=ROOT, capture_output=True, text=True)


def any_per_kloc() -> tuple[int, int]:
    """(lines that use ``Any`` outside imports, lines of code) over every package."""
    uses = lines = 0
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            for line in path.read_text(encoding="utf-8").splitlines():
                stripped = line.strip()
                if not stripped or stripped.startswith("#"):
                    continue
                lines += 1
                if not stripped.startswith(("from ", "import ")) and _ANY.search(stripped):
                    uses += 1
    return uses, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--plant", action="append", default=[], help="MODULE to which a type error is added"
    )
    parser.add_argument(
        "--plant-each", action="store_true", help="a type error in one module of every package"
    )
    args = parser.parse_args(argv)
    planted = list(args.plant) + (list(PLANT_EACH) if args.plant_each else [])
    with tempfile.TemporaryDirectory(prefix="gelloforce-types-") as tmp:
        shadows = []
        for i, module in enumerate(planted):
            source = module_path(module)
            shadow = Path(tmp) / f"{i}_{source.name}"
            shadow.write_text((ROOT / source).read_text(encoding="utf-8") + PLANTED)
            shadows.append((source, shadow))
        done = run_mypy(shadows)
    print(to_checkout_paths(done.stdout).strip())
    if done.stderr.strip():
        print(done.stderr.strip(), file=sys.stderr)
    uses, lines = any_per_kloc()
    print(
        f"Any: {uses} lines in {lines / 1000:.1f} kLOC of code = {1000 * uses / lines:.1f} "
        "per kLOC (issue 29's target: 3)"
    )
    return 0 if done.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
