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


def test_paper_protocol_sets_the_papers_settings_and_says_what_still_differs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 26: the flag sets the demonstrations, seeds, rollouts, model, ensembling and
    rollout mode, prints each change, and names what no flag makes the same here. Seen
    before anything runs: the overlapping seed ranges it is given are then refused."""
    from gelloforce.learning.paper_protocol import PAPER_SETTINGS, apply_paper_settings

    out = tmp_path / "x"
    argv = ["experiment", "--paper-protocol", "--tasks", "nut_assembly", "--episodes", "50"]
    argv += ["--seeds", "1"]
    # 25 demonstrations from seed 0 and report seeds from 10: refused after the changes.
    assert main([*argv, "--report-seed-start", "10", "--out", str(out)]) == 2
    printed = capsys.readouterr()
    assert "--paper-protocol: episodes: 50 -> 25" in printed.out
    assert "--paper-protocol: seeds: 1 -> 3" in printed.out
    assert "--paper-protocol: preset: small -> paper" in printed.out
    assert (
        "tasks: nut_assembly -> nut_assembly,door_opening,drawer_opening,whiteboard_erasing"
        in printed.out
    )
    assert "still differs: " in printed.out and "scripted expert" in printed.out
    assert "overlap" in printed.err and not out.exists()

    class Options:
        pass

    options = Options()
    for name, value in PAPER_SETTINGS.items():
        setattr(options, name, value)
    assert apply_paper_settings(options) == []  # nothing to change: nothing printed


def test_a_miss_fraction_outside_0_1_is_refused_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x"
    assert main(["experiment", "--miss-fraction", "1.5", "--out", str(out)]) == 2
    assert "miss_fraction must be in [0, 1], got 1.5" in capsys.readouterr().err
    assert not out.exists()
    assert main(["experiment", "--miss-tasks", "drawer_opening,door", "--out", str(out)]) == 2
    assert "miss_tasks ['door'] are not tasks" in capsys.readouterr().err
    assert not out.exists()
