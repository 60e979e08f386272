"""The checkout reads as the package it installs as (issue 29, item 4).

``gelloforce/<layer>`` are committed relative links to the top-level folders, so an IDE,
mypy, pyright, import-linter and ``python -m gelloforce`` follow ``gelloforce.control``
into ``control/`` with nothing installed; the wheel gets real folders (tools/check_layers.py
checks that side).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("app", "control", "sim", "learning", "studies", "episode", "frontend")


def test_each_package_is_a_relative_link_to_its_top_level_folder():
    for name in PACKAGES:
        link = ROOT / "gelloforce" / name
        assert link.is_symlink(), f"gelloforce/{name} is not a link"
        assert os.readlink(link) == f"../{name}"  # relative: any clone, any path
        assert link.resolve() == (ROOT / name).resolve()
    assert (ROOT / "gelloforce" / "py.typed").is_file()  # typed for whoever installs it


def test_the_checkout_imports_and_runs_without_the_install():
    """Drop the editable install's finder and site-packages' gelloforce: what is left is
    the checkout on sys.path, which must be enough."""
    code = (
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in repr(f)]\n"
        "sys.path.insert(0, '.')\n"
        "import gelloforce.control.messages as m, gelloforce.app.cli as cli\n"
        "print(m.__file__); print(cli.__file__)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    for line in done.stdout.split():
        assert Path(line).is_relative_to(ROOT / "gelloforce"), line
    module = subprocess.run(
        [
            sys.executable,
            "-c",
            code.replace("import gelloforce.control", "import runpy\nimport gelloforce.control")
            + "sys.argv = ['gelloforce', '--help']\nrunpy.run_module('gelloforce', run_name='__main__')\n",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert module.returncode == 0, module.stderr
    assert "usage: gelloforce" in module.stdout
