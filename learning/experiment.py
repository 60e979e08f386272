"""The paper's Table I: success rate per task for position-only vs position+force ACT.

tasks × inputs × seeds → (record once per task) → train → evaluate → table. Every stage
leaves its artefact on disk and is skipped when the artefact is already there, so an
interrupted experiment is re-run with the same command and resumes where it stopped:
demonstrations are completed seed by seed, training resumes from its checkpoint, and a
finished evaluation is never repeated.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

# Re-exported: the names the experiment's users import from here.
from gelloforce.learning.stages import DIAGNOSTIC, Leg, env_state_width

if TYPE_CHECKING:
    from gelloforce.learning.backends.board import StageBoard
    from gelloforce.learning.stages import Stage
    from gelloforce.learning.storage import Storage

__all__ = [
    "DIAGNOSTIC",
    "Backend",
    "ExperimentConfig",
    "Leg",
    "env_state_width",
    "fisher_tests",
    "run_experiment",
    "write_table",
]


@dataclass
class ExperimentConfig:
    tasks: tuple[str, ...] = ("nut_assembly", "door_opening")
    inputs: tuple[str, ...] = ("position", "position+force")
    seeds: int = 3
    rollouts: int = 15
    episodes: int = 25
    preset: str = "small"
    steps: int | None = None
    cameras: dict[str, tuple[int, int]] = field(
        default_factory=lambda: {"wrist": (48, 64), "scene": (48, 64)}
    )
    controller: str = "fp"
    k_f: float = 0.015
    #: Time limit of one rollout (simulated seconds).
    rollout_seconds: float = 25.0
    #: Share of demonstrations recorded with DART noise (sim.dart); 0 = clean only.
    dart_fraction: float = 0.0
    #: Operator-like randomness in the experts (speed, pauses, misses); off = deterministic.
    expert_variation: bool = False
    #: Also train and roll out the diagnostic learner (objects' poses in place of images,
    #: position inputs) per task and seed: it separates "cannot see" from "cannot act".
    diagnostic: bool = False
    execution: str = "temporal_ensembling"
    ensemble_decay: float = 0.01
    query_period: int | None = None
    #: Which policy of a run is rolled out: ``last`` or ``best`` (lowest validation loss,
    #: a loss that uses the CVAE latent of the true future, so a weak criterion).
    policy: str = "last"
    #: Processes recording demonstrations at once (one simulated rig each).
    record_workers: int = 1
    #: Choose each run's policy by rollouts: keep ``snapshots`` policies during training
    #: (evenly spaced, the last one included) and roll each out ``select_rollouts``
    #: times on selection seeds (500+, neither demonstrations nor the held-out
    #: evaluation seeds); the one with most successes (ties: the later) is evaluated.
    #: 0 keeps ``policy``.
    select_rollouts: int = 0
    snapshots: int = 4
    #: Legs (train + choose + evaluate one policy) run at once, each in its own process
    #: with its share of the cores (see :func:`_run_legs`); 1 = in this process.
    parallel_runs: int = 1

    def __post_init__(self) -> None:
        from gelloforce.learning.act.config import INPUTS
        from gelloforce.learning.act.ensembling import SCHEDULERS

        if self.parallel_runs < 1:
            raise ValueError(f"parallel_runs must be >= 1, got {self.parallel_runs}")
        if self.seeds < 1 or self.rollouts < 1 or self.episodes < 2:
            raise ValueError("seeds and rollouts must be >= 1 and episodes >= 2")
        if self.execution not in SCHEDULERS:
            raise ValueError(f"execution must be one of {sorted(SCHEDULERS)}")
        if self.policy not in ("last", "best"):
            raise ValueError(f"policy must be 'last' or 'best', got {self.policy!r}")
        if not 0.0 <= self.dart_fraction <= 1.0:
            raise ValueError(f"dart_fraction must be in [0, 1], got {self.dart_fraction}")
        bad = [i for i in self.inputs if i not in INPUTS]
        if bad:
            raise ValueError(f"unknown inputs {bad}; choose from {list(INPUTS)}")
        if not self.cameras:
            raise ValueError("ACT needs at least one camera")


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | Path,
    progress: bool = True,
    backend: Backend | None = None,
) -> dict[str, Any]:
    """Run (or resume) the experiment into ``out_dir``; returns the report.

    ``out_dir`` is a folder, or for a backend that runs stages elsewhere (Ray) any
    storage root :class:`~gelloforce.learning.storage.Storage` opens (a path on a shared
    filesystem, an fsspec URL). ``backend`` decides only where and when each stage runs
    (default: :class:`~gelloforce.learning.backends.local.LocalBackend`); the stages,
    the report, Table I and its plot are the same whichever ran them.
    """
    from gelloforce.learning.backends.board import StageBoard
    from gelloforce.learning.backends.local import LocalBackend
    from gelloforce.learning.stages import legs as all_legs
    from gelloforce.learning.stages import plan
    from gelloforce.learning.storage import Storage

    backend = backend if backend is not None else LocalBackend()
    storage = Storage(out_dir)
    if storage.is_local:
        storage.local_path().mkdir(parents=True, exist_ok=True)
    storage.write_text("experiment_config.json", json.dumps(asdict(config), indent=2))
    t0 = time.perf_counter()
    stages = plan(config)
    board = StageBoard(stages, backend.name)
    outcomes = backend.run(stages, config, storage, board, progress)
    timings: dict[str, float] = {}
    for outcome in outcomes.values():
        timings.update(outcome["timings_s"])
    results: dict[str, dict[str, list[float]]] = {}
    counts: dict[str, dict[str, list[int]]] = {}  # task -> label -> [successes, rollouts]
    for leg in all_legs(config):  # in table order, whichever finished first
        evaluation = outcomes[f"eval/{leg.tag}"]["evaluation"]
        results.setdefault(leg.task, {}).setdefault(leg.label, [])
        results[leg.task][leg.label].append(float(evaluation["success_rate"]))
        counts.setdefault(leg.task, {}).setdefault(leg.label, [0, 0])
        counts[leg.task][leg.label][0] += sum(bool(r["success"]) for r in evaluation["rollouts"])
        counts[leg.task][leg.label][1] += len(evaluation["rollouts"])
    tests = fisher_tests(counts, config.inputs)
    with _report_dir(storage) as report_dir:
        table = write_table(results, config, report_dir, tests)
        # Keep the timings of stages finished by earlier (interrupted) calls: a resumed
        # experiment reports the cost of the whole experiment, not only of its last leg.
        results_name = "experiment_results.json"
        previous = (
            json.loads(storage.read_text(results_name)) if storage.exists(results_name) else {}
        )
        calls = [*previous.get("legs_wall_s", []), time.perf_counter() - t0]
        report = {
            "results": results,
            # A resumed leg's record/<task> entry only checked the data; keep the real cost.
            "timings_s": {
                **previous.get("timings_s", {}),
                **{
                    k: v
                    for k, v in timings.items()
                    if not (k.startswith("record/") and k in previous.get("timings_s", {}))
                },
            },
            "wall_s": calls[-1],
            "legs_wall_s": calls,
            #: The stages this call actually ran (the rest was reused from disk).
            "stages_run": sorted(timings),
            "backend": backend.name,
            "stage_overhead_s": _overheads(board.snapshot()),
            "table": table,
            "rollout_counts": counts,
            "fisher_exact": tests,
        }
        (report_dir / results_name).write_text(json.dumps(report, indent=2))
    return report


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


def _overheads(snapshot: dict[str, Any]) -> dict[str, float]:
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
    ) -> dict[str, dict[str, Any]]:
        """Each stage's outcome by key (``timings_s``; ``evaluation`` for eval stages),
        running those not finished yet, each after the stage it depends on."""
        ...


def fisher_tests(
    counts: dict[str, dict[str, list[int]]], inputs: tuple[str, ...]
) -> dict[str, dict[str, Any]]:
    """Two-sided Fisher's exact test per task between the first two input sets, on the
    rollouts pooled over seeds (success/failure counts; scipy.stats.fisher_exact)."""
    from scipy.stats import fisher_exact

    if len(inputs) < 2:
        return {}
    a, b = inputs[0], inputs[1]
    tests = {}
    for task, by_label in counts.items():
        if a not in by_label or b not in by_label:
            continue
        (sa, na), (sb, nb) = by_label[a], by_label[b]
        odds, p_value = fisher_exact([[sa, na - sa], [sb, nb - sb]])
        tests[task] = {
            "a": a,
            "b": b,
            "successes_a": sa,
            "rollouts_a": na,
            "successes_b": sb,
            "rollouts_b": nb,
            "odds_ratio": float(odds),
            "p_value": float(p_value),
        }
    return tests


def write_table(
    results: dict[str, dict[str, list[float]]],
    config: ExperimentConfig,
    out: Path,
    tests: dict[str, dict[str, float]] | None = None,
) -> str:
    """Table I layout (success rate %, mean ± std over seeds) as Markdown, CSV and a bar plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = list(config.inputs) + ([DIAGNOSTIC] if config.diagnostic else [])
    header = "| Task | " + " | ".join(columns) + " |"
    lines = [header, "|" + "---|" * (len(columns) + 1)]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(
        ["task", "inputs", "seeds", "mean_success_pct", "std_success_pct", "per_seed_pct"]
    )
    for task, by_inputs in results.items():
        cells = []
        for inputs in columns:
            if inputs not in by_inputs:
                cells.append("—")
                continue
            rates = 100 * np.asarray(by_inputs[inputs])
            cells.append(f"{rates.mean():.1f} ± {rates.std():.1f}")
            writer.writerow(
                [
                    task,
                    inputs,
                    len(rates),
                    f"{rates.mean():.2f}",
                    f"{rates.std():.2f}",
                    " ".join(f"{r:.1f}" for r in rates),
                ]
            )
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    markdown = "\n".join(lines) + (
        f"\n\nSuccess rate (%) over {config.rollouts} rollouts, mean ± std over {config.seeds} seed(s); "
        f"ACT preset `{config.preset}`, {config.episodes} demonstrations per task.\n"
    )
    for task, test in (tests or {}).items():
        markdown += (
            f"\n{task}: {test['a']} {test['successes_a']}/{test['rollouts_a']} vs "
            f"{test['b']} {test['successes_b']}/{test['rollouts_b']}, Fisher's exact test "
            f"(two-sided) p = {test['p_value']:.3g}"
        )
    if tests:
        markdown += "\n"
    (out / "table1.md").write_text(markdown)
    (out / "table1.csv").write_text(buffer.getvalue())

    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.8 / len(columns)
    tasks = list(results)
    for k, inputs in enumerate(columns):
        means = [100 * np.mean(results[t].get(inputs, [np.nan])) for t in tasks]
        stds = [100 * np.std(results[t].get(inputs, [np.nan])) for t in tasks]
        ax.bar(np.arange(len(tasks)) + k * width, means, width, yerr=stds, capsize=4, label=inputs)
    ax.set_xticks(np.arange(len(tasks)) + width * (len(columns) - 1) / 2, tasks)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.legend()
    ax.set_title("ACT success rate: position vs position+force")
    fig.tight_layout()
    fig.savefig(out / "table1.png", dpi=120)
    plt.close(fig)
    return markdown
