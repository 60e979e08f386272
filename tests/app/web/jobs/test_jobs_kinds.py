"""Job kinds registry (app/web/jobs/kinds.py): validated parameters -> argv the real CLI accepts."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.app.cli import build_parser
from gelloforce.app.web.jobs.kinds import JOB_KINDS, JobParamsError, build_argv, validate_params

MINIMAL = {"train": {"data": "episodes"}, "eval": {"run": "runs/a"}, "experiment": {}}


@pytest.mark.parametrize("kind", sorted(JOB_KINDS))
def test_every_kind_builds_an_argv_the_cli_parses(kind: str, tmp_path: Path) -> None:
    argv = build_argv(kind, validate_params(kind, MINIMAL[kind]), tmp_path / "run")
    assert argv[1:3] == ["-m", "gelloforce.app.cli"] and argv[3] == kind
    args = build_parser().parse_args(argv[3:])
    assert callable(args.func)
    assert str(tmp_path / "run") in " ".join(argv)  # outputs always go to the job's folder


def test_values_travel_as_separate_arguments_never_a_shell_string(tmp_path: Path) -> None:
    params = validate_params("train", {"data": "a b; rm -rf ~", "seed": "7", "steps": 5})
    argv = build_argv("train", params, tmp_path)
    assert "a b; rm -rf ~" in argv and argv[argv.index("--seed") + 1] == "7"


@pytest.mark.parametrize(
    ("kind", "params", "message"),
    [
        ("eval", {"run": "r", "controller": "magic"}, "controller"),
        ("eval", {"run": "r", "k_f": float("nan")}, "k_f"),
        ("experiment", {"tasks": "nut_assembly;reboot"}, "tasks"),
        ("train", {"data": "x\n--resume"}, "data"),
    ],
)
def test_bad_values_name_the_field(kind: str, params: dict, message: str) -> None:
    with pytest.raises(JobParamsError, match=message):
        validate_params(kind, params)


def test_an_experiment_job_names_its_backend(tmp_path: Path) -> None:
    """The job form's backend reaches the CLI; the cluster comes from the server's setting."""
    argv = build_argv("experiment", validate_params("experiment", {"backend": "ray"}), tmp_path)
    assert argv[argv.index("--backend") + 1] == "ray"
    assert build_parser().parse_args(argv[3:]).backend == "ray"
    with pytest.raises(JobParamsError, match="backend"):
        validate_params("experiment", {"backend": "slurm"})


def test_an_experiment_job_plants_misses_where_told(tmp_path: Path) -> None:
    """The form's miss tasks reach the CLI as one argument; unset, none is passed (every task)."""
    params = {"miss_fraction": 0.2, "miss_tasks": "drawer_opening,whiteboard_erasing"}
    argv = build_argv("experiment", validate_params("experiment", params), tmp_path)
    assert argv[argv.index("--miss-tasks") + 1] == "drawer_opening,whiteboard_erasing"
    assert build_parser().parse_args(argv[3:]).miss_tasks == "drawer_opening,whiteboard_erasing"
    unset = build_argv("experiment", validate_params("experiment", {}), tmp_path)
    assert "--miss-tasks" not in unset
    with pytest.raises(JobParamsError, match="miss_tasks"):
        validate_params("experiment", {"miss_tasks": "drawer_opening;reboot"})
