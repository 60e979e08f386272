"""The paper's Table I: success rate per task for position-only vs position+force ACT.

tasks × inputs × seeds → (record once per task) → train → evaluate → table. Every stage
leaves its artefact on disk and is skipped when the artefact is already there, so an
interrupted experiment is re-run with the same command and resumes where it stopped:
demonstrations are completed seed by seed, training resumes from its checkpoint, and a
finished evaluation is never repeated.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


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


#: Column label of the diagnostic learner (env_state in place of images).
DIAGNOSTIC = "diagnostic"


def _done_training(run_dir: Path) -> bool:
    progress = run_dir / "progress.jsonl"
    if not progress.exists():
        return False
    for line in progress.read_text().splitlines()[::-1]:
        if line.strip():
            return json.loads(line).get("event") == "done"
    return False


def run_experiment(
    config: ExperimentConfig, out_dir: str | Path, progress: bool = True
) -> dict[str, Any]:
    # Import the training stack (torchvision -> torch._dynamo -> triton's bundled LLVM)
    # before the recorder opens MuJoCo's EGL context (Mesa's llvmpipe, another LLVM):
    # loaded in the other order, the two LLVMs collide and the process segfaults.
    import gelloforce.learning.train  # noqa: F401
    from gelloforce.sim.demonstrations import DemonstrationSettings, record_demonstrations

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "experiment_config.json").write_text(json.dumps(asdict(config), indent=2))
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    results: dict[str, dict[str, list[float]]] = {}
    counts: dict[str, dict[str, list[int]]] = {}  # task -> label -> [successes, rollouts]
    for task in config.tasks:
        data_dir = out / "data" / task
        start = time.perf_counter()
        summary = record_demonstrations(
            DemonstrationSettings(
                task=task,
                episodes=config.episodes,
                controller=config.controller,
                k_f=config.k_f,
                cameras=config.cameras,
                dart_fraction=config.dart_fraction,
                expert_variation=config.expert_variation,
            ),
            data_dir,
            progress=progress,
            workers=config.record_workers,
        )
        timings[f"record/{task}"] = time.perf_counter() - start
        print(f"{task}: demonstrations {summary['successes']}/{summary['episodes']} successful")
    legs = [
        Leg(task, label, inputs, seed)
        for task in config.tasks
        for label, inputs in _labels(config)
        for seed in range(config.seeds)
    ]
    outcomes = _run_legs(legs, config, out, progress)
    for leg in legs:  # in table order, whichever finished first
        evaluation, leg_timings = outcomes[leg.tag]
        timings.update(leg_timings)
        results.setdefault(leg.task, {}).setdefault(leg.label, [])
        results[leg.task][leg.label].append(float(evaluation["success_rate"]))
        counts.setdefault(leg.task, {}).setdefault(leg.label, [0, 0])
        counts[leg.task][leg.label][0] += sum(bool(r["success"]) for r in evaluation["rollouts"])
        counts[leg.task][leg.label][1] += len(evaluation["rollouts"])
    tests = fisher_tests(counts, config.inputs)
    table = write_table(results, config, out, tests)
    # Keep the timings of stages finished by earlier (interrupted) calls: a resumed
    # experiment reports the cost of the whole experiment, not only of its last leg.
    previous_path = out / "experiment_results.json"
    previous = json.loads(previous_path.read_text()) if previous_path.exists() else {}
    legs_wall_s = [*previous.get("legs_wall_s", []), time.perf_counter() - t0]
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
        "wall_s": legs_wall_s[-1],
        "legs_wall_s": legs_wall_s,
        #: The stages this call actually ran (the rest was reused from disk).
        "stages_run": sorted(timings),
        "table": table,
        "rollout_counts": counts,
        "fisher_exact": tests,
    }
    (out / "experiment_results.json").write_text(json.dumps(report, indent=2))
    return report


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


def _labels(config: ExperimentConfig) -> list[tuple[str, str]]:
    labels = [(inputs, inputs) for inputs in config.inputs]
    if config.diagnostic:
        labels.append((DIAGNOSTIC, "position"))
    return labels


def _run_legs(
    legs: list[Leg], config: ExperimentConfig, out: Path, progress: bool
) -> dict[str, tuple[dict[str, Any], dict[str, float]]]:
    """Every leg's evaluation and stage timings, ``config.parallel_runs`` legs at a time.

    Legs are independent once the demonstrations exist. On a CPU the small networks do
    not keep two threads busy (matrices of 64-128 wide), so two one-thread processes do
    about twice the work of one two-thread process; each worker gets its share of the
    cores. Workers are spawned (not forked: torch and MuJoCo hold threads), write every
    artefact themselves, and their progress goes to each run's progress.jsonl; the main
    process shows one bar over the legs. Resuming works as with one process.
    """
    if config.parallel_runs <= 1 or len(legs) <= 1:
        return {leg.tag: run_leg(leg, config, out, progress) for leg in legs}
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    workers = min(config.parallel_runs, len(legs))
    threads = max(1, (os.cpu_count() or 1) // workers)
    outcomes: dict[str, tuple[dict[str, Any], dict[str, float]]] = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {pool.submit(run_leg, leg, config, out, False, threads): leg for leg in legs}
        bar = tqdm(total=len(legs), desc="experiment legs", unit="leg", disable=not progress)
        try:
            for future in as_completed(futures):
                leg = futures[future]
                outcomes[leg.tag] = future.result()
                bar.update(1)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        finally:
            bar.close()
    return outcomes


def run_leg(
    leg: Leg, config: ExperimentConfig, out: Path, progress: bool, threads: int | None = None
) -> tuple[dict[str, Any], dict[str, float]]:
    """Train (or resume), choose and evaluate one leg; a finished stage is not redone.

    Returns the evaluation (as stored in ``eval/``) and the wall time of each stage this
    call ran. A module-level function so a worker process can run it.
    """
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.evaluate import EVAL_SEED_OFFSET
    from gelloforce.learning.train import train
    from gelloforce.learning.train_config import TrainConfig

    if threads:
        import torch

        torch.set_num_threads(threads)
    timings: dict[str, float] = {}
    tag = leg.tag
    data_dir = out / "data" / leg.task
    run_dir = out / "runs" / tag
    eval_path = out / "eval" / f"{tag.replace('/', '__')}.json"
    if not _done_training(run_dir):
        start = time.perf_counter()
        chosen = preset(config.preset)
        overrides = dict(chosen.train_overrides)
        if config.steps is not None:
            overrides["steps"] = config.steps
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
                1, int(overrides.get("steps", 300)) // config.snapshots
            )
        train_cfg = TrainConfig(
            data_dir=str(data_dir),
            out_dir=str(run_dir),
            seed=leg.seed,
            progress_bar=progress,
            **overrides,
        )
        train(train_cfg, model_cfg, resume=(run_dir / "checkpoint_last.pt").exists())
        timings[f"train/{tag}"] = time.perf_counter() - start
    which = config.policy
    if config.select_rollouts and not eval_path.exists():
        start = time.perf_counter()
        which = select_policy(
            run_dir, leg.task, config, out / "selection" / eval_path.name, progress
        )
        timings[f"select/{tag}"] = time.perf_counter() - start
    if eval_path.exists():
        evaluation = json.loads(eval_path.read_text())
    else:
        start = time.perf_counter()
        result = roll_out(
            run_dir, leg.task, config, config.rollouts, EVAL_SEED_OFFSET, which, progress
        )
        evaluation = {**result.to_dict(), "policy": which}
        eval_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = eval_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(evaluation, indent=2, default=str))
        tmp.replace(eval_path)
        timings[f"eval/{tag}"] = time.perf_counter() - start
    print(f"{tag}: success {100 * evaluation['success_rate']:.0f}%", flush=True)
    return evaluation, timings


#: Rollout seeds that choose a policy among a run's snapshots: neither the
#: demonstrations' (0..) nor the held-out evaluation seeds (1000..).
SELECTION_SEED_OFFSET = 500


def roll_out(
    run_dir: Path,
    task: str,
    config: ExperimentConfig,
    rollouts: int,
    seed_offset: int,
    which: str,
    progress: bool,
) -> Any:
    """Rollouts of one of a run's policies with the experiment's controller, time limit
    and execution settings (:func:`learning.evaluate.evaluate`)."""
    from gelloforce.learning.evaluate import evaluate

    return evaluate(
        run_dir,
        task,
        rollouts,
        controller=config.controller,
        k_f=config.k_f,
        seed_offset=seed_offset,
        progress=progress,
        max_duration_s=config.rollout_seconds,
        execution=config.execution,
        ensemble_decay=config.ensemble_decay,
        query_period=config.query_period,
        which=which,
    )


def select_policy(
    run_dir: Path, task: str, config: ExperimentConfig, record: Path, progress: bool
) -> str:
    """The run's policy with most successes over ``config.select_rollouts`` selection
    rollouts (ties: the later one), as a ``which`` for :func:`learning.evaluate.evaluate`.
    Each candidate's outcome is stored in ``record`` as it finishes (resumable)."""
    from gelloforce.learning import checkpoint as ckpt

    done = json.loads(record.read_text()) if record.exists() else {}
    candidates = [f"step{step}" for step in ckpt.snapshot_steps(run_dir)] or ["last"]
    for which in candidates:
        if which in done:
            continue
        result = roll_out(
            run_dir, task, config, config.select_rollouts, SELECTION_SEED_OFFSET, which, progress
        )
        done[which] = sum(bool(r["success"]) for r in result.rollouts)
        record.parent.mkdir(parents=True, exist_ok=True)
        tmp = record.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=2))
        tmp.replace(record)
    best = max(candidates, key=lambda w: (done[w], candidates.index(w)))
    print(f"{run_dir}: selection successes {done} -> {best}")
    return best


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
