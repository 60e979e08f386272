"""An experiment's stages (record a task, train a policy, evaluate it) and how each runs.

Every backend runs the same stage functions on an output folder laid out the same way
(``data/<task>``, ``runs/<tag>``, ``eval/<tag>.json``): the local backend on the
experiment's folder itself, the Ray backend on a node-local scratch copy that it then
publishes (:mod:`gelloforce.learning.storage`). Each stage knows its inputs, its
outputs and the commit file whose presence says it finished, so "resume skips finished
stages" is one check for both.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Required, TypedDict

if TYPE_CHECKING:
    from gelloforce.learning.evaluate import StoredEvaluation
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.storage import Storage

#: Column label of the diagnostic learner (env_state in place of images).
DIAGNOSTIC = "diagnostic"

#: (step, total) of a running stage, for progress displays.
ProgressFn = Callable[[int, int], None]

SUMMARY_NAME = "recording_summary.json"
RUN_PROGRESS = "progress.jsonl"


class StageOutcome(TypedDict, total=False):
    """What a stage returns (:func:`run_stage`): the wall time of each part it ran, and
    the evaluation of an eval stage or the recording summary of a record stage."""

    timings_s: Required[dict[str, float]]
    evaluation: StoredEvaluation
    summary: Mapping[str, object]


class ProgressRecord(TypedDict, total=False):
    """The fields of a progress.jsonl record that a follower reads (records hold more)."""

    event: str
    step: int
    total_steps: int


@dataclass(frozen=True)
class Leg:
    """One cell's run: train one policy on a task's demonstrations, choose, evaluate."""

    task: str
    label: str
    """Table column: an input set, or :data:`DIAGNOSTIC`."""
    inputs: str
    seed: int

    @property
    def tag(self) -> str:
        return f"{self.task}/{self.label.replace('+', '_')}/seed{self.seed}"

    @property
    def file_name(self) -> str:
        return self.tag.replace("/", "__")


@dataclass(frozen=True)
class Stage:
    """One unit of scheduling: ``record`` a task, ``train`` or ``eval`` one leg."""

    kind: str
    task: str
    leg: Leg | None = None

    def __post_init__(self) -> None:
        if self.kind not in STAGE_KINDS:
            raise ValueError(f"stage kind must be one of {STAGE_KINDS}, got {self.kind!r}")
        if (self.leg is None) != (self.kind == "record"):
            raise ValueError("record stages have no leg; train and eval stages have one")

    @property
    def key(self) -> str:
        """``record/<task>``, ``train/<tag>`` or ``eval/<tag>``: also the timings' keys."""
        return f"record/{self.task}" if self.leg is None else f"{self.kind}/{self.leg.tag}"

    @property
    def cell(self) -> str:
        """The table cell the stage serves (the task, for a recording)."""
        return self.task if self.leg is None else self.leg.tag

    def depends_on(self) -> Stage:
        """The stage whose outputs this one reads (record stages: none, see ``plan``)."""
        if self.kind == "train":
            return Stage("record", self.task)
        if self.kind == "eval":
            return Stage("train", self.task, self.leg)
        raise ValueError("a record stage depends on nothing")

    def outputs(self) -> list[tuple[str, str | None]]:
        """(path, commit file inside it or None) of what the stage publishes; commit last."""
        if self.leg is None:
            return [(f"data/{self.task}", SUMMARY_NAME)]
        if self.kind == "train":
            return [(f"runs/{self.leg.tag}", RUN_PROGRESS)]
        name = f"{self.leg.file_name}.json"
        return [(f"selection/{name}", None), (f"eval/{name}", None)]  # selection: optional

    def inputs(self) -> list[str]:
        """What the stage reads: its dependency's outputs, and its own partial ones."""
        if self.leg is None:
            return [f"data/{self.task}"]  # episodes of an interrupted recording are kept
        if self.kind == "train":
            return [f"data/{self.task}"]
        return [f"runs/{self.leg.tag}", f"selection/{self.leg.file_name}.json"]


STAGE_KINDS = ("record", "train", "eval")


def labels(config: ExperimentConfig) -> list[tuple[str, str]]:
    """(table column, model inputs) of every column."""
    columns = [(inputs, inputs) for inputs in config.inputs]
    if config.diagnostic:
        columns.append((DIAGNOSTIC, "position"))
    return columns


def legs(config: ExperimentConfig) -> list[Leg]:
    """Every cell's leg in table order."""
    return [
        Leg(task, label, inputs, seed)
        for task in config.tasks
        for label, inputs in labels(config)
        for seed in range(config.seeds)
    ]


def plan(config: ExperimentConfig) -> list[Stage]:
    """Every stage, each after the one it depends on."""
    stages = [Stage("record", task) for task in config.tasks]
    for leg in legs(config):
        stages += [Stage("train", leg.task, leg), Stage("eval", leg.task, leg)]
    return stages


def is_done(stage: Stage, storage: Storage, config: ExperimentConfig) -> bool:
    """Whether ``stage``'s outputs are committed in ``storage``, or no longer needed, so
    that resuming skips it: a leg with an evaluation needs no training, a task whose legs
    are all evaluated no demonstrations (a folder restored from an experiment's record
    on another machine has the evaluations without either: learning.experiment_record)."""
    if stage.leg is None:
        if task_evaluated(stage.task, storage, config):
            return True
        path = f"data/{stage.task}/{SUMMARY_NAME}"
        if not storage.exists(path):
            return False
        summary = json.loads(storage.read_text(path))
        demonstrations = config.seed_ranges()[0]
        return summary.get("seeds", []) == list(
            range(demonstrations.start, demonstrations.stop)
        ) and (summary.get("settings", {}).get("task") == stage.task)
    if leg_evaluated(stage.leg, storage):
        return True
    if stage.kind == "train":
        path = f"runs/{stage.leg.tag}/{RUN_PROGRESS}"
        return storage.exists(path) and training_done(storage.read_text(path))
    return False


def leg_evaluated(leg: Leg, storage: Storage) -> bool:
    """The leg's report evaluation is stored (its cell is final)."""
    return storage.exists(f"eval/{leg.file_name}.json")


def task_evaluated(task: str, storage: Storage, config: ExperimentConfig) -> bool:
    """Every leg of ``task`` is evaluated: nothing will read its demonstrations again."""
    return all(leg_evaluated(leg, storage) for leg in legs(config) if leg.task == task)


def stored_outcome(stage: Stage, storage: Storage) -> StageOutcome:
    """The outcome of a stage already finished in ``storage`` (see :func:`is_done`), as
    :func:`run_stage` returns it when there is nothing left to run."""
    if stage.kind != "eval" or stage.leg is None:
        return {"timings_s": {}}
    evaluation = json.loads(storage.read_text(f"eval/{stage.leg.file_name}.json"))
    return {"timings_s": {}, "evaluation": evaluation}


def training_done(progress_text: str) -> bool:
    """A run's progress.jsonl ends with its ``done`` record."""
    for line in progress_text.splitlines()[::-1]:
        if line.strip():
            return json.loads(line).get("event") == "done"
    return False


def run_stage(
    stage: Stage,
    config: ExperimentConfig,
    out: Path,
    *,
    progress: bool = False,
    threads: int | None = None,
    device: str = "cpu",
    on_progress: ProgressFn | None = None,
) -> StageOutcome:
    """Run one stage on the experiment folder ``out``; a finished part is not redone.

    Returns ``{"timings_s": {key: seconds}}`` (empty when nothing had to run), plus the
    ``evaluation`` for an eval stage and the recording ``summary`` for a record stage.
    """
    if threads:
        import torch

        torch.set_num_threads(threads)
    if stage.leg is None:
        return record_stage(stage.task, config, out, progress=progress, on_progress=on_progress)
    if stage.kind == "train":
        return train_stage(
            stage.leg, config, out, progress=progress, device=device, on_progress=on_progress
        )
    return eval_stage(stage.leg, config, out, progress=progress, on_progress=on_progress)


def record_stage(
    task: str,
    config: ExperimentConfig,
    out: Path,
    *,
    progress: bool = False,
    workers: int = 1,
    on_progress: ProgressFn | None = None,
) -> StageOutcome:
    """Record (or complete) a task's demonstrations in ``out/data/<task>``; nothing when
    every leg of the task is evaluated already (see :func:`is_done`)."""
    from gelloforce.learning.storage import Storage

    if task_evaluated(task, Storage(out), config):
        print(f"{task}: every leg is evaluated; its demonstrations are not needed")
        return {"timings_s": {}}
    # Import the training stack (torchvision -> torch._dynamo -> triton's bundled LLVM)
    # before the recorder opens MuJoCo's EGL context (Mesa's llvmpipe, another LLVM):
    # loaded in the other order, the two LLVMs collide and the process segfaults.
    import gelloforce.learning.train  # noqa: F401
    from gelloforce.sim.demonstration_settings import DemonstrationSettings
    from gelloforce.sim.demonstrations import record_demonstrations

    start = time.perf_counter()
    data_dir = out / "data" / task
    watcher = _EpisodeCounter(data_dir, config.episodes, on_progress) if on_progress else None
    try:
        summary = record_demonstrations(
            DemonstrationSettings(
                task=task,
                episodes=config.episodes,
                controller=config.controller,
                k_f=config.k_f,
                cameras=config.cameras,
                dart_fraction=config.dart_fraction,
                expert_variation=config.expert_variation,
                miss_fraction=config.miss_fraction_for(task),
                seed_start=config.demo_seed_start,
            ),
            data_dir,
            progress=progress,
            workers=workers,
        )
    finally:
        if watcher is not None:
            watcher.stop()
    from gelloforce.learning.stage_times import add_recording_seconds

    seconds = time.perf_counter() - start
    print(f"{task}: demonstrations {summary['successes']}/{summary['episodes']} successful")
    if not summary.get("new_episodes"):  # it only checked data an earlier call recorded
        return {"timings_s": {}, "summary": summary}
    add_recording_seconds(data_dir, seconds)  # kept with the data, for later reports
    return {"timings_s": {f"record/{task}": seconds}, "summary": summary}


def train_stage(
    leg: Leg,
    config: ExperimentConfig,
    out: Path,
    *,
    progress: bool = False,
    device: str = "cpu",
    on_progress: ProgressFn | None = None,
) -> StageOutcome:
    """Train (or resume) one leg's policy in ``out/runs/<tag>``; nothing if it is done,
    or if the leg is evaluated already (see :func:`is_done`)."""
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.storage import Storage
    from gelloforce.learning.train import train
    from gelloforce.learning.train_config import TrainConfig

    data_dir = out / "data" / leg.task
    run_dir = out / "runs" / leg.tag
    progress_file = run_dir / RUN_PROGRESS
    if progress_file.exists() and training_done(progress_file.read_text()):
        return {"timings_s": {}}
    if leg_evaluated(leg, Storage(out)):
        return {"timings_s": {}}
    from gelloforce.learning.checkpoint import CHECKPOINT_NAME

    checkpoint = run_dir / CHECKPOINT_NAME
    if run_dir.exists() and not checkpoint.exists():
        # Killed before its first checkpoint: nothing to resume from, and train() would
        # refuse the folder as another run's. Its few steps are started again. (No
        # worker of a killed sitting still writes here: local.py's _die_with_driver.)
        print(f"{leg.tag}: the earlier training left no checkpoint; starting it again")
        for child in run_dir.iterdir():  # the folder itself may be a link: keep it
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    start = time.perf_counter()
    chosen = preset(config.preset)
    overrides = chosen.overrides_for(config.steps)
    if leg.label == DIAGNOSTIC:
        model_cfg = chosen.model.replace(
            inputs=leg.inputs, camera_names=(), env_state_dim=env_state_width(data_dir)
        )
    else:
        model_cfg = chosen.model.replace(
            inputs=leg.inputs, camera_names=tuple(sorted(config.cameras))
        )
    if config.select_rollouts:
        overrides["snapshot_every_steps"] = max(
            1, int(overrides.get("steps", TrainConfig.steps)) // config.snapshots
        )
    train_cfg = TrainConfig(
        data_dir=str(data_dir),
        out_dir=str(run_dir),
        seed=leg.seed,
        progress_bar=progress,
        device=device,
        **overrides,
    )

    def report(record: dict[str, object]) -> None:
        step = record.get("step")
        if on_progress is not None and isinstance(step, int):
            on_progress(step, train_cfg.steps)

    train(
        train_cfg,
        model_cfg,
        resume=checkpoint.exists(),
        on_progress=report if on_progress else None,
    )
    return {"timings_s": {f"train/{leg.tag}": time.perf_counter() - start}}


def eval_stage(
    leg: Leg,
    config: ExperimentConfig,
    out: Path,
    *,
    progress: bool = False,
    on_progress: ProgressFn | None = None,
) -> StageOutcome:
    """Choose (``select_rollouts``) and evaluate one leg's policy into ``out/eval/``, on
    the report seeds (``config.report_seed_start``...)."""
    from gelloforce.learning.rollouts import roll_out, select_policy

    timings: dict[str, float] = {}
    run_dir = out / "runs" / leg.tag
    eval_path = out / "eval" / f"{leg.file_name}.json"
    which = config.policy
    if config.select_rollouts and not eval_path.exists():
        start = time.perf_counter()
        record = out / "selection" / eval_path.name
        resumed = record.exists()
        which = select_policy(run_dir, leg.task, config, record, progress)
        if not resumed:  # a selection resumed part-way knows only its own part's time
            timings[f"select/{leg.tag}"] = time.perf_counter() - start
    evaluation: StoredEvaluation
    if eval_path.exists():
        evaluation = json.loads(eval_path.read_text())
    else:
        start = time.perf_counter()
        # Always written: a parallel leg's parent process follows it from there.
        progress_dir = leg_progress_files(leg, out)["eval"].parent
        progress_dir.mkdir(parents=True, exist_ok=True)
        watcher = _ProgressTail(progress_dir / RUN_PROGRESS, on_progress) if on_progress else None
        try:
            result = roll_out(
                run_dir,
                leg.task,
                config,
                config.rollouts,
                config.report_seed_start,
                which,
                progress,
                progress_dir=progress_dir,
            )
        finally:
            if watcher is not None:
                watcher.stop()
        timings[f"eval/{leg.tag}"] = time.perf_counter() - start
        # The seconds go into the stored evaluation: the report of a later sitting (this
        # one may be killed before it reports) still knows what the leg cost.
        evaluation = {**result.to_dict(), "policy": which, "timings_s": timings}
        eval_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = eval_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(evaluation, indent=2, default=str))
        tmp.replace(eval_path)
    print(f"{leg.tag}: success {100 * evaluation['success_rate']:.0f}%", flush=True)
    return {"timings_s": timings, "evaluation": evaluation}


def env_state_width(data_dir: Path) -> int:
    """Width of the task objects' state recorded with the demonstrations."""
    from gelloforce.episode import list_episodes, load_episode

    episode = load_episode(list_episodes(data_dir)[0], load_images=False)
    if episode.env_state is None:
        raise ValueError(
            f"{data_dir}: the demonstrations have no env_state (recorded before it existed); "
            "record them again for the diagnostic learner"
        )
    return int(episode.env_state.shape[1])


def leg_progress_files(leg: Leg, out: Path) -> dict[str, Path]:
    """Where a leg's training and evaluation append their progress (step, total_steps),
    which the process that started the leg can follow without hearing from it."""
    return {
        "train": out / "runs" / leg.tag / RUN_PROGRESS,
        "eval": out / "logs" / leg.file_name / RUN_PROGRESS,
    }


def last_progress(path: Path) -> ProgressRecord | None:
    """The last complete record of a progress file (None: no file or no record yet)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    for line in text.splitlines()[::-1]:
        if line.strip():
            try:
                record: ProgressRecord = json.loads(line)
            except json.JSONDecodeError:  # a line being written
                continue
            return record if isinstance(record, dict) else None
    return None


class _Poller:
    """Calls ``probe`` once a second on a daemon thread until stopped (progress only)."""

    def __init__(self, probe: Callable[[], None]) -> None:
        import threading

        self._stop = threading.Event()
        self._probe = probe
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(1.0):
            try:
                self._probe()
            except Exception:  # any error: a progress display must never fail a stage
                continue

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


class _EpisodeCounter(_Poller):
    """Episodes on disk out of the total: a recording's progress."""

    def __init__(self, data_dir: Path, total: int, report: ProgressFn) -> None:
        super().__init__(lambda: report(len(list(data_dir.glob("episode_*.hdf5"))), total))


class _ProgressTail(_Poller):
    """The last step/total_steps of a progress.jsonl that another part of the stage writes."""

    def __init__(self, path: Path, report: ProgressFn) -> None:
        def probe() -> None:
            if not path.exists():
                return
            lines = [line for line in path.read_text().splitlines() if line.strip()]
            if lines:
                record = json.loads(lines[-1])
                report(int(record["step"]), int(record["total_steps"]))

        super().__init__(probe)
