"""The job kinds a user may launch, each mapped to a ``gelloforce`` CLI invocation.

Parameters are validated by a pydantic model per kind and turned into an argv list
(never a shell string), so nothing a user types reaches a shell. Outputs always go to
the job's own folder: a job cannot be told to overwrite another's files.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Generic, Literal, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError
from pydantic.config import JsonDict

from gelloforce.app.web.schemas.feedback import FeedbackLawName, Gain
from gelloforce.control.feedback.gain_limits import DEFAULT_K_F
from gelloforce.learning.act.config import DEFAULT_PRESET
from gelloforce.learning.experiment import config_default as _experiment_default
from gelloforce.learning.policy_choice import DEFAULT_POLICY, POLICY_PATTERN
from gelloforce.learning.rollout_modes import DEFAULT_ROLLOUTS

#: What a job's outputs folder is called inside data_dir/jobs/<id>/.
RUN_DIR_NAME = "run"
PROGRESS_FILE = "progress.jsonl"

_NAME = r"^[a-z][a-z0-9_]{0,63}$"
_NAME_LIST = r"^[a-z][a-z0-9_]{0,63}(,[a-z][a-z0-9_]{0,63})*$"
_PATH_FIELD = Field(min_length=1, max_length=1000, pattern=r"^[^\x00\n\r]+$")


def _preset(name: str) -> str:
    from gelloforce.learning.act.config import preset

    preset(name)  # ValueError naming the presets; pydantic reports it as a 422
    return name


def _preset_enum(schema: JsonDict) -> None:
    from gelloforce.learning.act.config import PRESETS

    schema["enum"] = [*sorted(PRESETS)]  # a list of JsonValue (sorted gives a list[str])


#: A preset of learning.act.config.PRESETS, read from the registry (never a copy).
PresetName = Annotated[str, AfterValidator(_preset), Field(json_schema_extra=_preset_enum)]


class JobParamsError(ValueError):
    """Parameters that a job kind refuses; the message names the field."""


class TrainParams(BaseModel):
    """``gelloforce train``: ACT on a folder of episodes."""

    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True)

    data: str = _PATH_FIELD
    """Folder of episode files."""
    inputs: Literal["position", "position+force"] = "position+force"
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    preset: PresetName = DEFAULT_PRESET
    """Model and optimiser preset: cpu is the recipe this project trains with on a CPU
    (docs/learning.md), paper ACT's own (hours here)."""
    steps: int | None = Field(default=None, ge=1, le=10_000_000)
    """Optimiser steps; empty: the preset's."""


class EvalParams(BaseModel):
    """``gelloforce eval``: roll a trained policy out in a simulated task."""

    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True)

    run: str = _PATH_FIELD
    """Training run folder (holds config.json and the policy)."""
    task: str = Field(default="nut_assembly", pattern=_NAME)
    rollouts: int = Field(default=DEFAULT_ROLLOUTS, ge=1, le=1000)
    rollout_mode: Literal["leader", "operator_hand"] = "leader"
    """leader: the policy's targets replace the leader, as deployed (no feedback);
    operator_hand: they move the simulated hand on the virtual GELLO (earlier results)."""
    controller: FeedbackLawName = "fp"
    """Feedback law on the virtual GELLO (operator_hand rollouts only)."""
    k_f: Gain = DEFAULT_K_F
    """Its gain (operator_hand rollouts only)."""
    execution: Literal["temporal_ensembling", "chunk"] = "temporal_ensembling"
    policy: str = Field(default=DEFAULT_POLICY, pattern=POLICY_PATTERN)
    """Which of the run's policies: last, best, step<N> (a snapshot) or selected (the one
    the run's experiment reported for its leg)."""


class ExperimentParams(BaseModel):
    """``gelloforce experiment``: tasks x inputs x seeds -> train -> rollouts -> Table I.

    Every default is :class:`~gelloforce.learning.experiment.ExperimentConfig`'s (read
    through ``config_default``), the same the CLI shows, so the form launches what
    ``gelloforce experiment`` with no options would, and the design of
    ``results/table1_cpu_v5`` is a matter of filling it in (docs/learning.md)."""

    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True)

    tasks: str = Field(default=",".join(_experiment_default("tasks")), pattern=_NAME_LIST)
    """Comma-separated tasks (default: Table I's four)."""
    inputs: str = Field(
        default=",".join(_experiment_default("inputs")),
        pattern=r"^(position(\+force)?)(,position(\+force)?)*$",
    )
    """Comma-separated input sets, each a column pair of the table."""
    seeds: int = Field(default=_experiment_default("seeds"), ge=1, le=20)
    """Training seeds per cell: the unit of replication."""
    rollouts: int = Field(default=_experiment_default("rollouts"), ge=1, le=1000)
    """Report rollouts per trained policy, on the report seeds."""
    episodes: int = Field(default=_experiment_default("episodes"), ge=2, le=10_000)
    """Demonstrations recorded per task."""
    preset: PresetName = _experiment_default("preset")
    """ACT preset (cpu: this project's CPU recipe; paper: ACT's own)."""
    steps: int | None = Field(default=None, ge=1, le=10_000_000)
    """Training steps; empty: the preset's."""
    dart: float = Field(default=_experiment_default("dart_fraction"), ge=0.0, le=1.0)
    """Share of demonstrations recorded with DART noise (0: clean only)."""
    miss_fraction: float | None = Field(
        default=_experiment_default("miss_fraction"),
        ge=0.0,
        le=1.0,
        json_schema_extra={"placeholder": "the expert's own (0)"},
    )
    """Share of demonstrations whose first grasp is missed on purpose and recovered."""
    miss_tasks: str | None = Field(
        default=None,
        pattern=_NAME_LIST,
        json_schema_extra={"placeholder": "every task"},
    )
    """Comma-separated tasks that get those planted misses, the others none."""
    diagnostic: bool = _experiment_default("diagnostic")
    """Also train the learner that reads objects' poses instead of images."""
    select_rollouts: int = Field(default=_experiment_default("select_rollouts"), ge=0, le=1000)
    """Rollouts on the selection seeds that choose each run's snapshot (0: the last)."""
    snapshots: int = Field(default=_experiment_default("snapshots"), ge=1, le=50)
    """Policies kept per run for that choice."""
    ensemble_decay: float = Field(default=_experiment_default("ensemble_decay"), gt=0.0, le=10.0)
    """Temporal ensembling's m (ACT: 0.01)."""
    parallel_runs: int = Field(default=_experiment_default("parallel_runs"), ge=1, le=64)
    """Legs trained and rolled out at once, the cores shared among them."""
    workers: int | None = Field(
        default=None, ge=1, le=64, json_schema_extra={"placeholder": "the CPU count"}
    )
    """Processes recording demonstrations at once (empty: the CLI's default, the CPU
    count; the runner's own default, one, is for library callers)."""
    paper_protocol: bool = False
    """The paper's settings in place of these (printed in the log with what still differs)."""
    backend: Literal["local", "ray"] = "local"
    """Where the stages run: the web server's machine, or the Ray cluster of the
    server's ray_address setting (docs/cluster.md)."""


def _train_argv(p: TrainParams, out_dir: Path) -> list[str]:
    argv = ["train", "--data", p.data, "--inputs", p.inputs, "--seed", str(p.seed)]
    argv += ["--preset", p.preset, "--out", str(out_dir), "--no-progress-bar"]
    return argv + (["--steps", str(p.steps)] if p.steps is not None else [])


def _eval_argv(p: EvalParams, out_dir: Path) -> list[str]:
    argv = ["eval", "--run", p.run, "--task", p.task, "--rollouts", str(p.rollouts)]
    argv += ["--controller", p.controller, "--k-f", repr(p.k_f), "--execution", p.execution]
    argv += ["--rollout-mode", p.rollout_mode, "--policy", p.policy]
    return argv + ["--out", str(out_dir / "eval.json"), "--no-progress-bar"]


def _experiment_argv(p: ExperimentParams, out_dir: Path) -> list[str]:
    argv = ["experiment", "--tasks", p.tasks, "--inputs", p.inputs, "--seeds", str(p.seeds)]
    argv += ["--rollouts", str(p.rollouts), "--episodes", str(p.episodes), "--preset", p.preset]
    argv += ["--dart", repr(p.dart), "--ensemble-decay", repr(p.ensemble_decay)]
    argv += ["--select-rollouts", str(p.select_rollouts), "--snapshots", str(p.snapshots)]
    argv += ["--parallel-runs", str(p.parallel_runs)]
    argv += ["--out", str(out_dir), "--no-progress-bar", "--backend", p.backend]
    if p.workers is not None:
        argv += ["--workers", str(p.workers)]
    if p.miss_fraction is not None:
        argv += ["--miss-fraction", repr(p.miss_fraction)]
    if p.miss_tasks:
        argv += ["--miss-tasks", p.miss_tasks]
    argv += ["--diagnostic"] if p.diagnostic else []
    argv += ["--paper-protocol"] if p.paper_protocol else []
    return argv + (["--steps", str(p.steps)] if p.steps is not None else [])


def _check_train(params: Mapping[str, object]) -> None:
    """A training job that could only fail is refused before it launches: the run needs
    :data:`~gelloforce.learning.split.MIN_EPISODES` successful episodes (the ones it
    trains on) to split them into training and validation. A folder that does not
    exist yet is left to the job, which names it in its failure."""
    from gelloforce.learning.split import MIN_EPISODES, trainable_episodes

    data = Path(str(params["data"]))  # a str: validated by TrainParams
    if not data.is_dir():
        return
    count = len(trainable_episodes(data))
    if count < MIN_EPISODES:
        raise JobParamsError(
            f"train parameters: data: {count} successful episode(s) in {data.name}; "
            f"training needs at least {MIN_EPISODES} (1 train + 1 validation, the paper "
            "used 25): record more demonstrations first"
        )


P = TypeVar("P", bound=BaseModel)


@dataclass(frozen=True)
class JobKind(Generic[P]):
    """One launchable kind: its parameter model and how they become CLI arguments."""

    name: str
    title: str
    params_model: type[P]
    cli_args: Callable[[P, Path], list[str]]
    #: Checks of the (validated, confined) parameters against what is on disk, run
    #: before a job is queued; raises :class:`JobParamsError`.
    precheck: Callable[[Mapping[str, object]], None] | None = None

    def argv(self, params: Mapping[str, object], out_dir: Path) -> list[str]:
        """The CLI arguments of ``params``, validated by this kind's model."""
        return self.cli_args(self.params_model.model_validate(params), out_dir)


#: Each kind keeps its own parameter model's type (``cli_args`` takes that model).
KnownJobKind = JobKind[TrainParams] | JobKind[EvalParams] | JobKind[ExperimentParams]

_KINDS: tuple[KnownJobKind, ...] = (
    JobKind("train", "Train an ACT policy", TrainParams, _train_argv, _check_train),
    JobKind("eval", "Evaluate a policy", EvalParams, _eval_argv),
    JobKind("experiment", "Run the Table I experiment", ExperimentParams, _experiment_argv),
)
JOB_KINDS: dict[str, KnownJobKind] = {kind.name: kind for kind in _KINDS}


def validate_params(kind: str, params: Mapping[str, object]) -> dict[str, object]:
    """Check ``params`` for ``kind`` and return them with defaults filled in."""
    try:
        job_kind = JOB_KINDS[kind]
    except KeyError:
        raise JobParamsError(f"unknown job kind {kind!r}; known: {', '.join(JOB_KINDS)}") from None
    try:
        return job_kind.params_model.model_validate(params).model_dump()
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(x) for x in err['loc']) or 'params'}: {err['msg']}"
            for err in exc.errors()
        )
        raise JobParamsError(f"{kind} parameters: {problems}") from None


def precheck(kind: str, params: Mapping[str, object]) -> None:
    """Refuse parameters that the job could only fail on (:attr:`JobKind.precheck`)."""
    check = JOB_KINDS[kind].precheck
    if check is not None:
        check(params)


def build_argv(kind: str, params: Mapping[str, object], out_dir: Path) -> list[str]:
    """The full argv of the job process (``python -m app.cli <verb> ...``)."""
    return [sys.executable, "-m", "gelloforce.app.cli", *JOB_KINDS[kind].argv(params, out_dir)]
