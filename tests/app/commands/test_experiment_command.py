"""`gelloforce experiment`'s backend options (app/commands/experiment.py), refused before
anything is recorded or a cluster is joined."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.app.cli import main
from gelloforce.learning.backends import RayBackend, make_backend


def test_ray_options_need_the_ray_backend(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x"
    assert main(["experiment", "--ray-address", "127.0.0.1:1", "--out", str(out)]) == 2
    assert "--backend ray" in capsys.readouterr().err
    assert main(["experiment", "--max-retries", "1", "--out", str(out)]) == 2
    assert main(["experiment", "--backend", "ray", "--max-retries", "-1", "--out", str(out)]) == 2
    assert "max_retries must be >= 0" in capsys.readouterr().err
    assert not out.exists()


def test_backends_by_name() -> None:
    backend = make_backend("ray", address="10.0.0.1:6379", max_retries=1)
    assert isinstance(backend, RayBackend) and backend.max_retries == 1
    assert make_backend("local").name == "local"
    with pytest.raises(ValueError, match="unknown backend 'slurm'"):
        make_backend("slurm")
    with pytest.raises(ValueError, match="backend 'local'"):
        make_backend("local", address="x:1")
