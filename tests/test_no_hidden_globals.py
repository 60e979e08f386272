"""No import sets the environment (issue 29, item 5): MuJoCo's GL backend is chosen by
the programs (the CLI's main, tests/conftest.py, the benchmarks), not by importing the
scene module, so a program that sets another backend after importing gelloforce gets it."""

from __future__ import annotations

import os
import subprocess
import sys


def _run(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


def test_importing_the_simulation_leaves_the_gl_backend_to_the_program():
    code = (
        "import os, gelloforce.sim.panda_scene, gelloforce.sim.rig, gelloforce.learning.evaluate\n"
        "print(os.environ.get('MUJOCO_GL'))"
    )
    assert _run(code) == "None"


def test_the_cli_renders_offscreen_unless_told_otherwise():
    code = (
        "import os, contextlib, io\n"
        "from gelloforce.app.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    main([])\n"
        "print(os.environ.get('MUJOCO_GL'))"
    )
    assert _run(code) == "egl"
