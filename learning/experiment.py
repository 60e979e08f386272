"""The paper's Table I: success rate per task for position-only vs position+force ACT.

tasks × inputs × seeds → (record once per task) → train → evaluate → table. Every stage
leaves its artefact on disk and is skipped when the artefact is already there, so an
interrupted experiment is re-run with the same command and resumes where it stopped:
demonstrations are completed seed by seed, training resumes from its checkpoint, and a
finished evaluation is never repeated.

Scene seeds come from three disjoint ranges (:mod:`gelloforce.learning.seed_ranges`):
demonstrations, policy selection and the report; a folder made with other ranges is not
resumed. The table's statistics take the training seed as the unit of replication
(:mod:`gelloforce.learning.table_stats`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypedDict

from gelloforce.control.cameras import DEFAULT_CAMERA_HW, DEFAULT_CAMERA_NAMES
from gelloforce.learning.act.ensembling import ACT_ENSEMBLE_DECAY
from gelloforce.learning.failure_modes import FAILURE_MODES_NAME, failure_modes_markdown
from gelloforce.learning.policy_choice import DEFAULT_POLICY
from gelloforce.learning.rollout_modes import (
    DEFAULT_ROLLOUT_BATCH,
    DEFAULT_ROLLOUT_SECONDS,
    DEFAULT_ROLLOUTS,
    ROLLOUT_MODES,
)

# Re-exported: the names the experiment's users import from here.
from gelloforce.learning.seed_ranges import (
    DEMO_SEED_START,
    DEVELOPMENT_SEEDS,
    REPORT_SEED_START,
    SELECTION_SEED_START,
    SeedRange,
    check_disjoint,
    range_differences,
    seed_ranges_of,
)
from gelloforce.learning.stage_times import (
    Sitting,
    close_previous_sitting,
    describe_cost,
    experiment_seconds,
    record_sitting,
    sittings,
)
from gelloforce.learning.stages import DIAGNOSTIC, Leg, env_state_width
from gelloforce.learning.table_stats import (
    NO_SPREAD_DIFFERENCE,
    NO_SPREAD_INTERVAL,
    Cell,
    Comparison,
    DesignPower,
    TaskStatistics,
    describe_power,
    design_power,
    table_statistics,
)
from gelloforce.sim.demonstration_settings import DemonstrationSettings
from gelloforce.sim.task_names import TABLE_I_TASKS

if TYPE_CHECKING:
    from gelloforce.learning.backends.board import BoardSnapshot, StageBoard
    from gelloforce.learning.stages import Stage, StageOutcome
    from gelloforce.learning.storage import Storage

__all__ = [
    "DIAGNOSTIC",
    "Backend",
    "ExperimentConfig",
    "Leg",
    "env_state_width",
    "run_experiment",
    "write_table",
]


class SeedProtocol(TypedDict):
    """:func:`seed_protocol`: the report's record of the seeds (ranges as ``to_dict``)."""

    demonstrations: dict[str, int]
    selection: dict[str, int]
    report: dict[str, int]
    training_seeds: list[int]
    development: dict[str, int]
    report_overlaps_development: bool


class ExperimentReport(TypedDict):
    """What :func:`run_experiment` returns and writes to ``experiment_results.json``."""

    results: dict[str, dict[str, list[float]]]
    timings_s: dict[str, float]
    wall_s: float
    """This call's wall time."""
    legs_wall_s: list[float]
    """The wall time of every call that reported (a killed sitting did not)."""
    sittings: list[Sitting]
    """Every call, killed ones included, from the status file each left."""
    total_wall_s: float
    stages_run: list[str]
    backend: str
    stage_overhead_s: dict[str, float]
    table: str
    seed_protocol: SeedProtocol
    power: DesignPower
    statistics: dict[str, TaskStatistics]
    seed_counts: dict[str, dict[str, list[tuple[int, int]]]]
    rollout_counts: dict[str, dict[str, list[int]]]


@dataclass
class ExperimentConfig:
    tasks: tuple[str, ...] = TABLE_I_TASKS
    inputs: tuple[str, ...] = ("position", "position+force")
    seeds: int = 3
    rollouts: int = DEFAULT_ROLLOUTS
    episodes: int = DemonstrationSettings.episodes
    preset: str = "small"
    steps: int | None = None
    cameras: dict[str, tuple[int, int]] = field(
        default_factory=lambda: {name: DEFAULT_CAMERA_HW for name in DEFAULT_CAMERA_NAMES}
    )
    controller: str = DemonstrationSettings.controller
    k_f: float = DemonstrationSettings.k_f
    #: Time limit of one rollout (simulated seconds).
    rollout_seconds: float = DEFAULT_ROLLOUT_SECONDS
    #: Share of demonstrations recorded with DART noise (sim.dart); 0 = clean only.
    dart_fraction: float = DemonstrationSettings.dart_fraction
    #: Operator-like randomness in the experts (speed, pauses, misses); off = deterministic.
    expert_variation: bool = False
    #: Share of demonstrations whose first grasp is missed on purpose and recovered
    #: (:class:`~gelloforce.sim.demonstrations.DemonstrationSettings`; None: the
    #: expert's own). A planted miss looks like a good grasp to the cameras and differs
    #: in ``tau_ext``: the recoveries that give force inputs something to do.
    miss_fraction: float | None = None
    #: The tasks whose demonstrations get those planted misses (None: every task); the
    #: others are recorded with none. A miss the cameras cannot tell from a good grasp
    #: is label noise to a position-only policy: on the door, v6's 20 % misses took the
    #: same recipe from 85 % to 35 % on the development seeds (docs/learning.md,
    #: "Planted misses"), so a table that asks whether force helps plants them where the
    #: task's question needs them (the drawer, the whiteboard's skimming passes).
    miss_tasks: tuple[str, ...] | None = None
    #: Also train and roll out the diagnostic learner (objects' poses in place of images,
    #: position inputs) per task and seed: it separates "cannot see" from "cannot act".
    diagnostic: bool = False
    execution: str = "temporal_ensembling"
    ensemble_decay: float = ACT_ENSEMBLE_DECAY
    #: Where a rollout's targets go (:mod:`gelloforce.learning.evaluate`): ``leader``,
    #: the paper's deployment (the policy replaces the leader, no feedback anywhere), or
    #: ``operator_hand`` (the simulated hand on the virtual GELLO, FP feedback on; what
    #: the experiments before table1_cpu_v5 used).
    rollout_mode: str = "leader"
    query_period: int | None = None
    #: Rollouts run side by side in one evaluating process, their policy queries batched
    #: (:func:`learning.sim_rollout.run_leader_rollouts`; ``leader`` mode only, the hand
    #: mode runs one at a time). Each is the rollout it would be alone, up to float
    #: rounding in the network.
    rollout_batch: int = DEFAULT_ROLLOUT_BATCH
    #: Which policy of a run is rolled out: ``last`` or ``best`` (lowest validation loss,
    #: a loss that uses the CVAE latent of the true future, so a weak criterion).
    policy: str = DEFAULT_POLICY
    #: Processes recording demonstrations at once (one simulated rig each).
    record_workers: int = 1
    #: Choose each run's policy by rollouts: keep ``snapshots`` policies during training
    #: (evenly spaced, the last one included) and roll each out ``select_rollouts``
    #: times on the selection seeds (``selection_seed_start``...); the one with most
    #: successes (ties: the later) is evaluated. 0 keeps ``policy``.
    select_rollouts: int = 0
    snapshots: int = 4
    #: First scene seed of each range; the counts are ``episodes`` (the validation split
    #: is a subset of them), ``select_rollouts`` and ``rollouts``. The three ranges must
    #: be disjoint (:mod:`gelloforce.learning.seed_ranges`). Report seeds start at 2000:
    #: 1000-1019 chose the recipe's settings (:data:`DEVELOPMENT_SEEDS`).
    demo_seed_start: int = DEMO_SEED_START
    selection_seed_start: int = SELECTION_SEED_START
    report_seed_start: int = REPORT_SEED_START
    #: The pair of success rates (first, second input set) whose detection power the
    #: experiment states before it starts (default: the paper's drawer, 62 % vs 93 %),
    #: and the between-seed spread (logit scale) assumed for it: 0 = none.
    power_rates: tuple[float, float] = (0.62, 0.93)
    power_seed_sd: float = 0.0
    #: Legs (train + choose + evaluate one policy) run at once, each in its own process
    #: with its share of the cores (see :func:`_run_legs`); 1 = in this process.
    parallel_runs: int = 1

    def __post_init__(self) -> None:
        from gelloforce.learning.act.config import INPUTS
        from gelloforce.learning.act.ensembling import SCHEDULERS

        if self.rollout_batch < 1:
            raise ValueError(f"rollout_batch must be >= 1, got {self.rollout_batch}")
        if self.parallel_runs < 1:
            raise ValueError(f"parallel_runs must be >= 1, got {self.parallel_runs}")
        if self.seeds < 1 or self.rollouts < 1 or self.episodes < 2:
            raise ValueError("seeds and rollouts must be >= 1 and episodes >= 2")
        if self.execution not in SCHEDULERS:
            raise ValueError(f"execution must be one of {sorted(SCHEDULERS)}")
        if self.rollout_mode not in ROLLOUT_MODES:
            raise ValueError(f"rollout_mode must be one of {ROLLOUT_MODES}")
        if self.policy not in ("last", "best"):
            raise ValueError(f"policy must be 'last' or 'best', got {self.policy!r}")
        if not 0.0 <= self.dart_fraction <= 1.0:
            raise ValueError(f"dart_fraction must be in [0, 1], got {self.dart_fraction}")
        if self.miss_fraction is not None and not 0.0 <= self.miss_fraction <= 1.0:
            raise ValueError(f"miss_fraction must be in [0, 1], got {self.miss_fraction}")
        if self.miss_tasks is not None:
            self.miss_tasks = tuple(self.miss_tasks)  # a list when read back from JSON
            # Any Table I task, not only this call's: a folder may be run a task per sitting.
            strays = sorted(set(self.miss_tasks) - set(TABLE_I_TASKS))
            if strays:
                raise ValueError(f"miss_tasks {strays} are not tasks; choose from {TABLE_I_TASKS}")
        bad = [i for i in self.inputs if i not in INPUTS]
        if bad:
            raise ValueError(f"unknown inputs {bad}; choose from {list(INPUTS)}")
        if not self.cameras:
            raise ValueError("ACT needs at least one camera")
        if self.select_rollouts < 0:
            raise ValueError(f"select_rollouts must be >= 0, got {self.select_rollouts}")
        if self.snapshots < 1:
            raise ValueError(f"snapshots must be >= 1, got {self.snapshots}")
        if len(self.power_rates) != 2 or not all(0 <= r <= 1 for r in self.power_rates):
            raise ValueError(f"power_rates must be two rates in [0, 1], got {self.power_rates}")
        if self.power_seed_sd < 0:
            raise ValueError(f"power_seed_sd must be >= 0, got {self.power_seed_sd}")
        check_disjoint(self.seed_ranges())

    def miss_fraction_for(self, task: str) -> float | None:
        """The planted-miss fraction ``task``'s demonstrations are recorded with: the
        experiment's for a task of :attr:`miss_tasks` (or every task when that is None),
        none (0) for the others."""
        if self.miss_tasks is None or task in self.miss_tasks:
            return self.miss_fraction
        return 0.0

    def seed_ranges(self) -> tuple[SeedRange, SeedRange, SeedRange]:
        """The scene seeds of the demonstrations, of policy selection and of the report."""
        return seed_ranges_of(asdict(self))


def config_default(name: str) -> Any:
    """:class:`ExperimentConfig`'s default for field ``name``: the one source of the
    experiment's defaults, read by ``gelloforce experiment``'s options and by the web
    app's experiment form, so a changed default is one edit seen by all three."""
    found = next((f for f in fields(ExperimentConfig) if f.name == name), None)
    if found is None:
        raise KeyError(f"ExperimentConfig has no field {name!r}")
    if found.default is not MISSING:
        return found.default
    if found.default_factory is not MISSING:
        return found.default_factory()
    raise KeyError(f"ExperimentConfig.{name} has no default")


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | Path,
    progress: bool = True,
    backend: Backend | None = None,
) -> ExperimentReport:
    """Run (or resume) the experiment into ``out_dir``; returns the report.

    ``out_dir`` is a folder, or for a backend that runs stages elsewhere (Ray) any
    storage root :class:`~gelloforce.learning.storage.Storage` opens (a path on a shared
    filesystem, an fsspec URL). ``backend`` decides only where and when each stage runs
    (default: :class:`~gelloforce.learning.backends.local.LocalBackend`); the stages,
    the report, Table I and its plot are the same whichever ran them.
    """
    from gelloforce.learning.backends.board import StageBoard, write_snapshot
    from gelloforce.learning.backends.local import LocalBackend
    from gelloforce.learning.stages import legs as all_legs
    from gelloforce.learning.stages import plan
    from gelloforce.learning.storage import Storage

    check_disjoint(config.seed_ranges())  # the config may have been changed since made
    backend = backend if backend is not None else LocalBackend()
    storage = Storage(out_dir)
    saved = _check_resume(storage, config, out_dir)
    if storage.is_local:
        storage.local_path().mkdir(parents=True, exist_ok=True)
    written = asdict(config)
    # The folder holds every task any call ran into it (an experiment may be run a task
    # per sitting); the file says so, not only this call's tasks.
    earlier = [str(task) for task in (saved or {}).get("tasks", [])]
    written["tasks"] = earlier + [task for task in config.tasks if task not in earlier]
    # What each task's demonstrations were recorded with, whichever sitting recorded them.
    written["miss_fractions"] = {
        **(saved_miss_fractions(saved) if saved else {}),
        **{task: config.miss_fraction_for(task) for task in config.tasks},
    }
    storage.write_text(CONFIG_NAME, json.dumps(written, indent=2))
    power = design_power(
        config.power_rates, config.seeds, config.rollouts, seed_sd=config.power_seed_sd
    )
    print(f"Table I design: {describe_power(power)}", flush=True)
    t0 = time.perf_counter()
    stages = plan(config)
    close_previous_sitting(storage)  # before this sitting's board replaces its status
    board = StageBoard(stages, backend.name)
    write_snapshot(storage, board.snapshot())  # this sitting's start, before any stage
    outcomes = backend.run(stages, config, storage, board, progress)
    ran: set[str] = set()  # the parts this sitting ran (the rest was reused from disk)
    for outcome in outcomes.values():
        ran.update(outcome["timings_s"])
    results: dict[str, dict[str, list[float]]] = {}
    # task -> label -> (successes, rollouts) of each training seed, in seed order
    seed_counts: dict[str, dict[str, list[tuple[int, int]]]] = {}
    # task -> label -> every training seed's report rollouts (how they failed)
    rollouts: dict[str, dict[str, list[dict[str, object]]]] = {}
    for leg in all_legs(config):  # in table order, whichever finished first
        evaluation = outcomes[f"eval/{leg.tag}"]["evaluation"]
        rollouts.setdefault(leg.task, {}).setdefault(leg.label, []).extend(evaluation["rollouts"])
        results.setdefault(leg.task, {}).setdefault(leg.label, [])
        results[leg.task][leg.label].append(float(evaluation["success_rate"]))
        successes = sum(bool(r["success"]) for r in evaluation["rollouts"])
        seed_counts.setdefault(leg.task, {}).setdefault(leg.label, [])
        seed_counts[leg.task][leg.label].append((successes, len(evaluation["rollouts"])))
    statistics = table_statistics(seed_counts, config.inputs)
    wall_s = time.perf_counter() - t0
    record_sitting(storage, board.started_at, time.time(), finished=True)
    every_sitting = sittings(storage)
    results_name = "experiment_results.json"
    previous = json.loads(storage.read_text(results_name)) if storage.exists(results_name) else {}
    # Read back from the stages' own outputs, so a resumed experiment reports the cost
    # of every sitting, killed ones included (learning.stage_times); what an earlier
    # report knew and no output keeps (a folder begun before they kept it) stays.
    seconds = {**previous.get("timings_s", {}), **experiment_seconds(stages, storage)}
    with _report_dir(storage) as report_dir:
        table = write_table(statistics, config, report_dir, power)
        (report_dir / FAILURE_MODES_NAME).write_text(failure_modes_markdown(rollouts))
        # Beside the table, not in it: the table is the same on every backend and machine.
        (report_dir / COST_NAME).write_text(describe_cost(seconds, every_sitting))
        calls = [*previous.get("legs_wall_s", []), wall_s]
        report: ExperimentReport = {
            "results": results,
            "timings_s": seconds,
            "wall_s": wall_s,
            "legs_wall_s": calls,
            "sittings": every_sitting,
            "total_wall_s": sum(s["wall_s"] for s in every_sitting),
            #: The stages this call actually ran (the rest was reused from disk).
            "stages_run": sorted(ran),
            "backend": backend.name,
            "stage_overhead_s": _overheads(board.snapshot()),
            "table": table,
            "seed_protocol": seed_protocol(config),
            "power": power,
            #: Per task: each cell's per-seed rates, mean and 95 % interval; the CMH test
            #: by training seed, the per-seed difference and the pooled Fisher test.
            "statistics": statistics,
            "seed_counts": seed_counts,
            #: [successes, rollouts] pooled over training seeds.
            "rollout_counts": {
                task: {
                    label: [sum(s for s, _ in c), sum(n for _, n in c)]
                    for label, c in by_label.items()
                }
                for task, by_label in seed_counts.items()
            },
        }
        (report_dir / results_name).write_text(json.dumps(report, indent=2))
    return report


CONFIG_NAME = "experiment_config.json"
#: What the experiment cost, over all its sittings (:func:`stage_times.describe_cost`).
COST_NAME = "experiment_cost.md"


def _check_resume(
    storage: Storage, config: ExperimentConfig, out_dir: str | Path
) -> dict[str, Any] | None:
    """Refuse a folder whose artefacts were made with other seed ranges, as training
    refuses to resume a run with other settings: its recordings, choices and
    evaluations would be silently mixed with new ones (a folder saved before the ranges
    were configurable used :data:`~gelloforce.learning.seed_ranges.LEGACY_SEED_STARTS`).
    Returns the folder's saved config (None for a new folder)."""
    if not storage.exists(CONFIG_NAME):
        return None
    saved = json.loads(storage.read_text(CONFIG_NAME))
    differences = range_differences(seed_ranges_of(saved), config.seed_ranges())
    # Saved before the mode was a setting: every rollout then moved the operator's hand.
    saved_mode = saved.get("rollout_mode", "operator_hand")
    if saved_mode != config.rollout_mode:
        differences.append(f"rollout mode {saved_mode} vs {config.rollout_mode}")
    recorded = saved_miss_fractions(saved)
    saved_vary = bool(saved.get("expert_variation", False))
    for task in config.tasks:
        if task not in recorded:
            continue
        before = _planted(recorded[task], saved_vary)
        now = _planted(config.miss_fraction_for(task), config.expert_variation)
        if before != now:
            differences.append(f"{task}'s planted misses {before:g} vs {now:g}")
    if differences:
        raise ValueError(
            f"cannot resume {out_dir}: its seed ranges, rollout mode or planted misses "
            f"differ from this experiment's ({'; '.join(differences)}); use another output "
            "folder, or the folder's settings"
        )
    return saved


def _planted(fraction: float | None, expert_variation: bool) -> float:
    """The share of planted misses a recording got: None is the expert's own (0, or
    ``ExpertConfig.human_like``'s with the operator-like variation)."""
    if fraction is not None:
        return float(fraction)
    from gelloforce.sim.experts.base import ExpertConfig

    expert = ExpertConfig.human_like() if expert_variation else ExpertConfig()
    return expert.miss_probability


def saved_miss_fractions(saved: Mapping[str, Any]) -> dict[str, float | None]:
    """Each task's planted-miss fraction in a saved ``experiment_config.json``: its
    ``miss_fractions``, or for a folder saved before those were per task, the one
    fraction every task was recorded with."""
    if isinstance(saved.get("miss_fractions"), dict):
        return dict(saved["miss_fractions"])
    return {str(task): saved.get("miss_fraction") for task in saved.get("tasks", [])}


def seed_protocol(config: ExperimentConfig) -> SeedProtocol:
    """The report's record of which scene seeds did what, and of the training seeds."""
    demonstrations, selection, report = config.seed_ranges()
    return {
        "demonstrations": demonstrations.to_dict(),
        "selection": selection.to_dict(),
        "report": report.to_dict(),
        "training_seeds": list(range(config.seeds)),
        "development": DEVELOPMENT_SEEDS.to_dict(),
        "report_overlaps_development": report.overlaps(DEVELOPMENT_SEEDS),
    }


def describe_seed_protocol(config: ExperimentConfig) -> str:
    """The table caption's line on the seeds, flagging a report on development seeds."""
    demonstrations, selection, report = config.seed_ranges()
    held_out = (
        f"not held out: they overlap the {DEVELOPMENT_SEEDS}, which chose the recipe's settings"
        if report.overlaps(DEVELOPMENT_SEEDS)
        else f"held out from the others and from the {DEVELOPMENT_SEEDS}"
    )
    return (
        f"Scene seeds: {demonstrations} (the validation split among them), {selection}, "
        f"{report} ({held_out}); training seeds 0-{config.seeds - 1}."
    )


@contextlib.contextmanager
def _report_dir(storage: Storage) -> Iterator[Path]:
    """A local folder for the report files: the root itself, or one uploaded afterwards."""
    if storage.is_local:
        yield storage.local_path()
        return
    with tempfile.TemporaryDirectory(prefix="gelloforce-report-") as tmp:
        yield Path(tmp)
        for path in sorted(Path(tmp).iterdir()):
            storage.push(path, path.name)


def _overheads(snapshot: BoardSnapshot) -> dict[str, float]:
    """Seconds each stage that ran spent outside its own work: waiting for a worker once
    its inputs existed, starting, moving its inputs and outputs (backends that record
    ``ready_at`` and ``run_s``; the local backend runs in place and reports none)."""
    spent = {}
    for status in snapshot["stages"]:
        ready, end, run = status["ready_at"], status["finished_at"], status["run_s"]
        if ready is not None and end is not None and run is not None:
            spent[status["key"]] = max(0.0, end - ready - run)
    return spent


class Backend(Protocol):
    """Where and when an experiment's stages run (``learning/backends/``)."""

    name: str

    def run(
        self,
        stages: list[Stage],
        config: ExperimentConfig,
        storage: Storage,
        board: StageBoard,
        progress: bool,
    ) -> dict[str, StageOutcome]:
        """Each stage's outcome by key (``timings_s``; ``evaluation`` for eval stages),
        running those not finished yet, each after the stage it depends on."""
        ...


#: table1.csv's columns: one row per cell; the comparison columns (the second input set
#: against the first) are filled on the second input set's row only.
CSV_COLUMNS = [
    "task",
    "inputs",
    "seeds",
    "successes",
    "rollouts",
    "mean_success_pct",
    "ci_low_pct",
    "ci_high_pct",
    "interval",
    "std_success_pct",
    "per_seed_pct",
    "diff_vs",
    "diff_per_seed_pct",
    "diff_mean_pct",
    "diff_ci_low_pct",
    "diff_ci_high_pct",
    "cmh_p",
    "cmh_odds_ratio",
    "cmh_odds_ratio_ci_low",
    "cmh_odds_ratio_ci_high",
    "fisher_pooled_p",
    "demonstration_seeds",
    "selection_seeds",
    "report_seeds",
]


def _pct(value: float | None) -> str:
    return "" if value is None else f"{100 * value:.1f}"


def _num(value: float | None) -> str:
    return "—" if value is None else f"{value:.3g}"


def _span(seeds: SeedRange) -> str:
    return "" if seeds.count == 0 else f"{seeds.start}-{seeds.stop - 1}"


#: After an interval over the pooled rollouts where the seeds showed no spread.
NO_SPREAD_MARK = " †"


def _cell_text(cell: Cell) -> str:
    """``mean [low, high]`` (%), then the seeds' own rates, or the counts for one seed."""
    text = f"{_pct(cell['mean_rate'])} [{_pct(cell['ci_low'])}, {_pct(cell['ci_high'])}]"
    if cell["interval"] == NO_SPREAD_INTERVAL:
        text += NO_SPREAD_MARK
    if cell["seeds"] >= 2:
        return text + " (seeds: " + ", ".join(_pct(r) for r in cell["per_seed_rate"]) + ")"
    return text + f" ({cell['successes']}/{cell['rollouts']})"


def _comparison_row(task: str, comparison: Comparison) -> str:
    """The markdown comparison row of one task (differences in percentage points)."""
    cmh, diff, fisher = comparison["cmh"], comparison["difference"], comparison["fisher_pooled"]
    per_seed = ", ".join(f"{100 * d:+.1f}" for d in diff["per_seed"])
    mean = f"{100 * diff['mean']:+.1f}"
    low, high = diff["ci_low"], diff["ci_high"]  # both None with one seed, or neither
    if low is not None and high is not None:
        mean += f" [{100 * low:+.1f}, {100 * high:+.1f}]"
        if diff["interval"] == NO_SPREAD_DIFFERENCE:
            mean += NO_SPREAD_MARK
    odds = f"{_num(cmh['odds_ratio'])} [{_num(cmh['odds_ratio_ci_low'])}, "
    odds += f"{_num(cmh['odds_ratio_ci_high'])}]"
    return (
        f"| {task} | {per_seed} | {mean} | {odds} | {_num(cmh['p_value'])} | "
        f"{_num(fisher['p_value'])} |"
    )


def _csv_rows(
    statistics: dict[str, TaskStatistics], columns: list[str], config: ExperimentConfig
) -> list[list[object]]:
    """One row of :data:`CSV_COLUMNS` per cell present."""
    spans = [_span(r) for r in config.seed_ranges()]
    rows = []
    for task, entry in statistics.items():
        comparison = entry["comparison"]
        for inputs in columns:
            cell = entry["cells"].get(inputs)
            if cell is None:
                continue
            compared = [""] * 10
            if comparison is not None and inputs == comparison["b"]:
                cmh, diff = comparison["cmh"], comparison["difference"]
                compared = [
                    comparison["a"],
                    " ".join(f"{100 * d:.1f}" for d in diff["per_seed"]),
                    _pct(diff["mean"]),
                    _pct(diff["ci_low"]),
                    _pct(diff["ci_high"]),
                    *("" if v is None else f"{v:.4g}" for v in (cmh["p_value"], cmh["odds_ratio"])),
                    *(
                        "" if v is None else f"{v:.4g}"
                        for v in (cmh["odds_ratio_ci_low"], cmh["odds_ratio_ci_high"])
                    ),
                    f"{comparison['fisher_pooled']['p_value']:.4g}",
                ]
            rows.append(
                [
                    task,
                    inputs,
                    cell["seeds"],
                    cell["successes"],
                    cell["rollouts"],
                    f"{100 * cell['mean_rate']:.2f}",
                    f"{100 * cell['ci_low']:.2f}",
                    f"{100 * cell['ci_high']:.2f}",
                    cell["interval"],
                    f"{100 * cell['std_rate']:.2f}",
                    " ".join(_pct(r) for r in cell["per_seed_rate"]),
                    *compared,
                    *spans,
                ]
            )
    return rows


def write_table(
    statistics: dict[str, TaskStatistics],
    config: ExperimentConfig,
    out: Path,
    power: DesignPower | None = None,
) -> str:
    """Table I (success rate %, mean over training seeds [95 % interval]) and the
    seed-level comparison of the first two input sets, as Markdown and CSV, and its bar
    plot; ``statistics`` is :func:`~gelloforce.learning.table_stats.table_statistics`'s."""
    from gelloforce.learning.plot import plot_table1

    columns = list(config.inputs) + ([DIAGNOSTIC] if config.diagnostic else [])
    lines = ["| Task | " + " | ".join(columns) + " |", "|" + "---|" * (len(columns) + 1)]
    for task, entry in statistics.items():
        cells = [entry["cells"].get(inputs) for inputs in columns]
        lines.append(
            f"| {task} | " + " | ".join("—" if c is None else _cell_text(c) for c in cells) + " |"
        )
    one_seed = config.seeds == 1
    markdown = "\n".join(lines) + (
        f"\n\nSuccess rate (%): mean over {config.seeds} training seed(s) of each seed's "
        f"success over {config.rollouts} rollouts, [95 % interval]: "
        + (
            "with 1 training seed a Wilson interval over the rollouts (rollout-level: it "
            "says nothing of another training seed)"
            if one_seed
            else "a t interval over the training seeds; where every seed had the same rate "
            f"(no spread between seeds to measure) a Wilson interval over the pooled rollouts "
            f"instead, marked {NO_SPREAD_MARK.strip()} (rollout-level)"
        )
        + f". ACT preset `{config.preset}`, {config.episodes} demonstrations per task.\n"
        f"{describe_seed_protocol(config)}\n"
    )
    comparisons = {t: e["comparison"] for t, e in statistics.items() if e["comparison"]}
    if comparisons:
        first = next(iter(comparisons.values()))
        markdown += (
            f"\n{first['b']} against {first['a']}, training seed as the unit:\n\n"
            "| Task | per-seed difference (pp) | mean difference (pp) [95 % interval] | "
            "CMH odds ratio [95 %] | CMH p | pooled Fisher p |\n|---|---|---|---|---|---|\n"
            + "\n".join(_comparison_row(t, c) for t, c in comparisons.items())
            + "\n\nCMH: Cochran-Mantel-Haenszel test stratified by training seed (one 2x2 "
            "table per seed; odds ratio > 1: the second input set succeeds more). Pooled "
            "Fisher: Fisher's exact test (two-sided) on the rollouts pooled over seeds "
            "(treats rollouts as independent). Both are rollout-level: conditional on the "
            "policies these training seeds gave, they say nothing of another seed's; the "
            "seed-level answer is the mean difference's t interval. Difference interval: a "
            f"t interval over seeds, or, marked {NO_SPREAD_MARK.strip()}, where every seed "
            "had the same difference, Newcombe's interval on the pooled rollouts. —: no "
            "information (every rollout of both input sets had the same outcome in every "
            "seed, so no odds ratio exists).\n"
        )
    if power is not None:
        markdown += f"\nDesign: {describe_power(power)}.\n"
    (out / "table1.md").write_text(markdown)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(CSV_COLUMNS)
    writer.writerows(_csv_rows(statistics, columns, config))
    (out / "table1.csv").write_text(buffer.getvalue())
    plot_table1(statistics, columns, out / "table1.png")
    return markdown
