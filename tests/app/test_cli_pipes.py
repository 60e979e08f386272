"""`gelloforce ... | head`: a reader that goes away ends the command quietly (app/cli.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from gelloforce.episode.synthetic import write_synthetic_dataset

PROJECT_ROOT = Path(__file__).resolve().parents[2]


def test_dataset_info_into_a_closed_pipe_has_no_traceback(tmp_path: Path) -> None:
    data = tmp_path / "episodes"
    write_synthetic_dataset(data, 3, num_steps=10, cameras=("top",), image_hw=(8, 8))
    read_end, write_end = os.pipe()
    os.close(read_end)  # like `| head` that has already exited
    env = dict(os.environ)
    proc = subprocess.run(
        [sys.executable, "-m", "gelloforce.app.cli", "dataset", "info", "--json", str(data)],
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        timeout=120,
    )
    os.close(write_end)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.returncode == 141
