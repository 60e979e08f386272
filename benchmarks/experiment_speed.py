"""The experiment pipeline's speed, today's code against a baseline revision, in one run.

Usage: python benchmarks/experiment_speed.py [--baseline 1391f96 | --baseline-tree PATH]
    [--new REV | --tree PATH] [--rows train,train_pair] [--runs 3] [--steps 200]
    [--data DIR] [--clock wall|process] [--json PATH]
       python benchmarks/experiment_speed.py --quality [--quality-steps 600] [--seeds 0,1]

Each figure is a *row* of :data:`ROWS`: a measurement that a fresh worker process takes
with ``gelloforce`` imported from one checkout (``_common.import_from_tree``), so the
baseline runs its own code, not a flag in ours. The baseline is a commit, unpacked with
``git archive`` into a temporary folder (default 1391f96, the code before issue 27), or
another checkout. For every run the row is measured for the baseline and for this tree,
alternately (the baseline first in odd runs, second in even ones), so a change of load
hits both alike; printed are each side's runs, their medians with ranges, and the
ratio of each pair with its median and range, with the CPU (``lscpu``) and the load.

Rows now (more rows plug into :data:`ROWS`, e.g. rollouts per minute or recorded
simulated seconds per wall second: a function ``(tree_args) -> {"value": ...}`` run in
the worker, and how many workers run at once):

* ``train``: samples/s of one ``cpu``-preset training (``learning.train.train``, the
  whole loop: batches, augmentation, steps, validation every 50 steps, checkpoints and
  the loss plot every 100) with torch's default threads, on two 48x64 cameras (the
  experiment's default cameras, resized to 24x32 in the model), position+force inputs.
  The rate is taken between the first logged step after ``--warmup-steps`` and the last
  (set-up, the first steps and a compilation, where there is one, are left out and
  reported separately as the run's wall time).
* ``train_1t``: the same on one thread.
* ``train_pair``: two such trainings at once, one thread each (what an experiment runs
  with ``--parallel-runs 2``): the sum of their samples/s.
* ``rollout``: simulated seconds per wall second of an evaluation stage
  (``learning.evaluate.evaluate``, leader mode, ``--rollouts`` rollouts of
  ``--rollout-seconds`` on report seeds 2000...) of a ``cpu``-preset position+force
  policy on two 48x64 cameras, torch's default threads, set-up included. The policy is
  built here, not trained: the preset's network with random weights and statistics that
  put its targets within a hundredth of a radian of the arm's start, so every rollout
  engages and runs its whole time limit (a trained policy's rollout ends at success:
  a rate of ticks needs a fixed workload). Network, cameras and physics cost the same.
* ``rollout_b2``, ``rollout_b4``, ``rollout_b8``: the same with that many rollouts side
  by side and their queries batched (``batch``; a tree without it runs them one by one).
* ``rollout_pair_b4``: two evaluating processes at once, one thread each, batch 4 (the
  sum): what an experiment runs with ``--parallel-runs 2``.
* ``record``: simulated seconds per wall second of a record stage
  (``sim.demonstrations.record_demonstrations``, one worker, two 48x64 cameras, the
  scripted expert on ``--task``, ``--record-episodes`` episodes from seed 0), set-up
  included.

The workload is synthetic episodes (``--episodes`` x ``--episode-steps``) unless
``--data`` names recorded ones. The preset's schedule is kept, with its warm-up cut to a
tenth of ``--steps`` (a rate does not depend on the learning rate).

``--quality`` trains both trees on the same data with the same seeds for
``--quality-steps`` steps and prints their validation-loss curves side by side, with
the spread between seeds as the noise to compare the difference with.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _common import cpu_model, import_from_tree  # noqa: E402

#: The code before issue 27's training speed-ups.
DEFAULT_BASELINE = "1391f96"
CAMERAS = {"wrist": (48, 64), "scene": (48, 64)}


# --- rows: measured inside a worker process ----------------------------------------------


def _train_once(args: dict[str, Any]) -> dict[str, Any]:
    """One cpu-preset training of ``args["steps"]`` steps in this process (the tree's code)."""
    import torch

    if args.get("threads"):
        torch.set_num_threads(int(args["threads"]))
    import logging

    from gelloforce.learning.act.config import preset
    from gelloforce.learning.train import train
    from gelloforce.learning.train_config import TrainConfig

    logging.basicConfig(level=logging.ERROR)
    chosen = preset("cpu")
    steps = int(args["steps"])
    overrides = {**chosen.train_overrides, "steps": steps}
    overrides["warmup_steps"] = min(int(overrides.get("warmup_steps", 0)), steps // 10)
    overrides.update(args.get("overrides", {}))
    model_cfg = chosen.model.replace(
        inputs="position+force", camera_names=tuple(sorted(args["cameras"]))
    )
    out = Path(args["out"])
    cfg = TrainConfig(
        data_dir=args["data"],
        out_dir=str(out),
        seed=int(args.get("seed", 0)),
        progress_bar=False,
        **overrides,
    )
    clock = time.process_time if args.get("clock") == "process" else time.perf_counter
    marks: list[tuple[int, float]] = []
    history: list[dict[str, Any]] = []

    def on_progress(record: dict[str, Any]) -> None:
        if record["event"] == "step":
            marks.append((int(record["step"]), clock()))
            history.append({k: record.get(k) for k in ("step", "loss", "val_loss", "val_l1")})

    start = time.perf_counter()
    train(cfg, model_cfg, on_progress=on_progress)
    wall = time.perf_counter() - start
    warm = int(args.get("warmup_steps", 20))
    first = next((m for m in marks if m[0] >= warm), marks[0])
    last = marks[-1]
    rate = cfg.batch_size * (last[0] - first[0]) / (last[1] - first[1])
    import gelloforce.learning.train as train_module

    return {
        "value": rate,
        "wall_s": wall,
        "threads": torch.get_num_threads(),
        "module": train_module.__file__,
        "history": history,
    }


def _rollouts(args: dict[str, Any]) -> dict[str, Any]:
    """One evaluation stage in this process (the tree's ``evaluate``): simulated s / wall s."""
    import inspect

    import torch

    if args.get("threads"):
        torch.set_num_threads(int(args["threads"]))
    import gelloforce.learning.train  # noqa: F401  (torch's LLVM before Mesa's)
    from gelloforce.learning import evaluate as evaluate_module

    kwargs: dict[str, Any] = {}
    batch = int(args.get("batch", 1))
    if "batch" in inspect.signature(evaluate_module.evaluate).parameters:
        kwargs["batch"] = batch
    else:
        batch = 1  # the tree has no batched rollouts
    start = time.perf_counter()
    result = evaluate_module.evaluate(
        args["policy_run"],
        args["task"],
        int(args["rollouts"]),
        seed_offset=2000,
        progress=False,
        max_duration_s=float(args["rollout_seconds"]),
        which="last",
        rollout_mode="leader",
        **kwargs,
    )
    wall = time.perf_counter() - start
    simulated = sum(float(r["sim_duration_s"]) for r in result.rollouts)
    return {
        "value": simulated / wall,
        "wall_s": wall,
        "threads": torch.get_num_threads(),
        "module": evaluate_module.__file__,
        "batch": batch,
        "faults": [r["fault"] for r in result.rollouts if r.get("fault")],
    }


def _record(args: dict[str, Any]) -> dict[str, Any]:
    """One record stage in this process (the tree's recorder): simulated s / wall s."""
    import gelloforce.learning.train  # noqa: F401  (torch's LLVM before Mesa's)
    from gelloforce.sim import demonstrations

    settings = demonstrations.DemonstrationSettings(
        task=args["task"], episodes=int(args["record_episodes"]), cameras=dict(CAMERAS)
    )
    start = time.perf_counter()
    summary = demonstrations.record_demonstrations(settings, args["out"], progress=False)
    wall = time.perf_counter() - start
    from gelloforce.episode import list_episodes
    from gelloforce.episode.reader import load_metadata

    steps = sum(int(load_metadata(p).get("num_steps", 0)) for p in list_episodes(args["out"]))
    simulated = steps / settings.rate_hz
    return {
        "value": simulated / wall,
        "wall_s": wall,
        "threads": None,
        "module": demonstrations.__file__,
        "successes": summary.get("successes"),
    }


def benchmark_policy(run_dir: Path, task: str) -> Path:
    """A run folder with a ``cpu``-preset position+force policy that holds the arm near
    its start (see ``rollout`` in the module docstring); written by this tree's code,
    in the file format every tree since issue 26 reads."""
    import numpy as np
    import torch

    import gelloforce.learning.train  # noqa: F401  (torch's LLVM before Mesa's)
    from gelloforce.learning import checkpoint as ckpt
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.act.model import ACTModel
    from gelloforce.learning.act.normalization import MIN_STD, NormStats
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=task, seed=2000))
    try:
        rig.reset(2000)
        state = rig.follower.state()
        start = np.append(state.q_rad, state.gripper)
    finally:
        rig.close()
    torch.manual_seed(0)
    config = preset("cpu").model.replace(
        inputs="position+force", camera_names=tuple(sorted(CAMERAS)), pretrained_backbone_path=None
    )
    model = ACTModel(config)
    stats = NormStats(
        {"qpos": start, "effort": np.zeros(config.effort_dim), "action": start},
        {
            "qpos": np.ones(config.state_dim),
            "effort": np.ones(config.effort_dim),
            "action": np.full(config.state_dim, MIN_STD),
        },
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    payload = {
        "model": model.state_dict(),
        "model_config": config.to_dict(),
        "norm_stats": stats.to_dict(),
        "step": 0,
        "val_loss": float("nan"),
        "precision": "fp32",
    }
    ckpt.save_atomic(payload, run_dir / ckpt.LAST_POLICY_NAME)
    cameras = {name: list(hw) for name, hw in CAMERAS.items()}
    (run_dir / "config.json").write_text(json.dumps({"cameras": cameras}))
    return run_dir


def _profile_stages(args: dict[str, Any]) -> dict[str, Any]:
    """CPU milliseconds of each stage of one cpu-preset training step, in this tree: each
    stage's forward and backward alone on its real input shapes (one thread, median of
    ``repeats`` of per-call CPU time), beside the whole step; "other" is the step less
    the stages (autograd and Python glue between them)."""
    import inspect

    import torch

    torch.set_num_threads(1)
    import logging

    from gelloforce.episode import list_episodes
    from gelloforce.learning import train as train_module
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.act.model import ACTOutput, act_loss
    from gelloforce.learning.dataset import ChunkDataset, compute_stats
    from gelloforce.learning.seeding import deterministic
    from gelloforce.learning.train_config import TrainConfig
    from gelloforce.learning.train_state import TrainState

    logging.basicConfig(level=logging.ERROR)
    chosen = preset("cpu")
    config = chosen.model.replace(
        inputs="position+force", camera_names=tuple(sorted(args["cameras"])), backbone_norm="group"
    )
    episodes = list_episodes(args["data"])
    data = ChunkDataset(episodes, config, compute_stats(episodes, config))
    cfg = TrainConfig(
        data_dir=args["data"],
        out_dir=args["out"],
        **{**chosen.train_overrides, "steps": 1000, "warmup_steps": 10},
    )
    # Inside the tree's own deterministic() set-up, as its train() runs the steps.
    deterministic(0, torch.device("cpu")).__enter__()
    state = TrainState.new(config, cfg, torch.device("cpu"))
    model = state.model.train()
    base_lrs = [g["lr"] for g in state.optimizer.param_groups]
    cpu = torch.device("cpu")
    generator = torch.Generator().manual_seed(0)
    shift_in_batch = "shift_px" in inspect.signature(ChunkDataset.batch).parameters
    batch_size = cfg.batch_size

    def data_stage() -> None:
        indices = torch.randint(len(data), (batch_size,), generator=generator)
        if shift_in_batch:
            data.batch(indices, cpu, shift_px=cfg.augment_shift_px)
        else:
            from gelloforce.learning.augment import random_shift

            random_shift(data.batch(indices, cpu)["images"], cfg.augment_shift_px)

    batch = data.batch(torch.arange(batch_size), cpu)
    images, qpos, actions, is_pad = (batch[k] for k in ("images", "qpos", "actions", "is_pad"))
    with torch.no_grad():
        tokens, pos = model._image_tokens(images)
    memory_in = torch.randn(batch_size, tokens.shape[1] + 3, config.hidden_dim).requires_grad_()
    memory_pos = torch.randn(batch_size, tokens.shape[1] + 3, config.hidden_dim)
    query_pos = model.query_embed.weight.unsqueeze(0).expand(batch_size, -1, -1)
    zero_start = "None" in str(inspect.signature(type(model.decoder).forward).parameters["tgt"])

    def backward_of(stage: Callable[[], torch.Tensor]) -> Callable[[], None]:
        def run() -> None:
            stage().sum().backward()
            model.zero_grad(set_to_none=True)

        return run

    def decoder() -> torch.Tensor:
        tgt = None if zero_start else torch.zeros_like(query_pos)
        return model.action_head(model.decoder(tgt, memory_in, memory_pos, query_pos))

    pred = torch.randn(batch_size, config.chunk_size, config.action_dim, requires_grad=True)
    mu = torch.randn(batch_size, config.latent_dim, requires_grad=True)

    def loss() -> None:
        act_loss(ACTOutput(pred, mu, mu), actions, is_pad, config.kl_weight)["loss"].backward()

    def optimizer() -> None:
        for p in model.parameters():
            if p.grad is None:
                p.grad = torch.full_like(p, 1e-3)
        state.optimizer.step()

    def step() -> None:
        train_module._train_step(state, data, cfg, base_lrs, "fp32", cpu)

    stages: dict[str, Callable[[], None]] = {
        "data + augmentation": data_stage,
        "backbone (resize, ResNet, projection)": backward_of(
            lambda: model._image_tokens(images)[0]
        ),
        "CVAE encoder": backward_of(lambda: torch.cat(model._encode_style(qpos, actions, is_pad))),
        "policy encoder": backward_of(lambda: model.encoder(memory_in, memory_pos)),
        "decoder + action head": backward_of(decoder),
        "loss": loss,
        "optimizer (AdamW)": optimizer,
    }
    repeats = int(args.get("repeats", 15))

    def cpu_ms(fn: Callable[[], None]) -> float:
        for _ in range(2):
            fn()
        samples = []
        for _ in range(repeats):
            start = time.process_time()
            fn()
            samples.append(time.process_time() - start)
        return 1e3 * statistics.median(samples)

    figures = {name: cpu_ms(fn) for name, fn in stages.items()}
    whole = cpu_ms(step)
    figures["other (autograd, glue)"] = whole - sum(figures.values())
    data.close()
    return {
        "value": whole,
        "stages": figures,
        "threads": 1,
        "wall_s": 0.0,
        "module": train_module.__file__,
    }


@dataclass(frozen=True)
class Row:
    """One figure: ``measure`` runs in each of ``processes`` workers started at once;
    the row's value is the sum of theirs (one worker: its value)."""

    label: str
    unit: str
    measure: Callable[[dict[str, Any]], dict[str, Any]]
    processes: int = 1
    threads: int | None = None
    """torch threads in each worker (None: torch's default)."""
    extra: tuple[tuple[str, Any], ...] = ()
    """Arguments of this row's workers beyond the common ones (e.g. the batch)."""


#: The rows by name (``--rows``). To add one: a function of the worker's arguments that
#: returns ``{"value": float, ...}``, and a Row here.
ROWS: dict[str, Row] = {
    "train": Row("cpu preset training, default threads", "samples/s", _train_once),
    "train_1t": Row("cpu preset training, 1 thread", "samples/s", _train_once, threads=1),
    "profile": Row("cpu preset training step, CPU ms (1 thread)", "ms", _profile_stages, threads=1),
    "train_pair": Row(
        "two cpu preset trainings at once, 1 thread each (sum)",
        "samples/s",
        _train_once,
        processes=2,
        threads=1,
    ),
    "rollout": Row("evaluation, 1 rollout at a time", "sim s / wall s", _rollouts),
    "record": Row("record stage, 1 worker, two 48x64 cameras", "sim s / wall s", _record),
    **{
        f"rollout_b{b}": Row(
            f"evaluation, {b} rollouts side by side",
            "sim s / wall s",
            _rollouts,
            extra=(("batch", b),),
        )
        for b in (2, 4, 8)
    },
    "rollout_pair_b4": Row(
        "two evaluations at once, 1 thread and 4 rollouts side by side each (sum)",
        "sim s / wall s",
        _rollouts,
        processes=2,
        threads=1,
        extra=(("batch", 4),),
    ),
}


def _worker(spec: dict[str, Any]) -> None:
    import_from_tree(Path(spec["tree"]))
    result = ROWS[spec["row"]].measure(spec)
    print(json.dumps(result))


# --- the driver ------------------------------------------------------------------------


def unpack_revision(revision: str, into: Path) -> Path:
    """``revision`` of this repository unpacked into ``into`` (``git archive``)."""
    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", revision],
        capture_output=True,
        check=True,
    )
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    if not (into / "learning" / "train.py").is_file():
        raise SystemExit(f"{revision} is not a revision of this repository")
    return into


def _start(row_name: str, tree: Path, common: dict[str, Any], scratch: Path, i: int) -> Any:
    spec = {
        **common,
        **dict(ROWS[row_name].extra),
        "row": row_name,
        "tree": str(tree),
        "threads": ROWS[row_name].threads,
        "out": str(Path(tempfile.mkdtemp(dir=scratch)) / f"run{i}"),
    }
    return subprocess.Popen(
        [sys.executable, __file__, "--worker", json.dumps(spec)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tree,
    )


def _collect(proc: Any, tree: Path) -> dict[str, Any]:
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"worker for {tree} failed:\n{err[-3000:]}")
    return json.loads(out.strip().splitlines()[-1])


def _measure(row_name: str, tree: Path, common: dict[str, Any], scratch: Path) -> dict:
    """The row measured once for ``tree``: its workers started together, then summed."""
    procs = [_start(row_name, tree, common, scratch, i) for i in range(ROWS[row_name].processes)]
    results = [_collect(proc, tree) for proc in procs]
    return {
        "value": sum(r["value"] for r in results),
        "wall_s": max(r["wall_s"] for r in results),
        "threads": results[0].get("threads"),
        "module": results[0].get("module"),
        "workers": results,
    }


def _print_profile(results: dict[str, list[dict]]) -> None:
    """Per-stage CPU ms, median over the runs, and each stage's share of the step."""
    stages = list(results["baseline"][0]["workers"][0]["stages"])
    print(f"  {'stage':40s} {'baseline ms':>12s} {'share':>6s} {'new ms':>9s} {'share':>6s}")
    medians = {
        n: {k: statistics.median(r["workers"][0]["stages"][k] for r in runs) for k in stages}
        for n, runs in results.items()
    }
    steps = {n: statistics.median(r["value"] for r in runs) for n, runs in results.items()}
    for stage in stages:
        cells = [(medians[n][stage], 100 * medians[n][stage] / steps[n]) for n in results]
        print(
            f"  {stage:40s} {cells[0][0]:12.1f} {cells[0][1]:5.1f}% {cells[1][0]:9.1f} "
            f"{cells[1][1]:5.1f}%"
        )
    print(f"  {'whole step':40s} {steps['baseline']:12.1f} {'':6s} {steps['new']:9.1f}")


def _summary(values: list[float]) -> str:
    return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})"


def _dataset(args: argparse.Namespace, scratch: Path) -> Path:
    if args.data is not None:
        return args.data.resolve()
    from gelloforce.episode.synthetic import write_synthetic_dataset

    data = scratch / "data"
    write_synthetic_dataset(
        data, args.episodes, num_steps=args.episode_steps, cameras=tuple(CAMERAS), image_hw=(48, 64)
    )
    return data


def compare(args: argparse.Namespace, baseline: Path, tree: Path, scratch: Path) -> dict:
    data = _dataset(args, scratch)
    common = {
        "data": str(data),
        "cameras": sorted(CAMERAS),
        "steps": args.steps,
        "warmup_steps": args.warmup_steps,
        "clock": args.clock,
    }
    common.update(task=args.task, record_episodes=args.record_episodes)
    if any(row.startswith("rollout") for row in args.rows):
        # Importing the simulation here sets its rendering defaults (LP_NUM_THREADS) in
        # this process's environment; the workers must start with the caller's, so that
        # each tree sets its own.
        saved_env = dict(os.environ)
        policy_run = benchmark_policy(scratch / "policy", args.task)
        os.environ.clear()
        os.environ.update(saved_env)
        common.update(
            policy_run=str(policy_run),
            task=args.task,
            rollouts=args.rollouts,
            rollout_seconds=args.rollout_seconds,
        )
    trees = {"baseline": baseline, "new": tree}
    load_before = os.getloadavg()
    results: dict[str, dict[str, list[dict]]] = {}
    for row in args.rows:
        results[row] = {name: [] for name in trees}
        for run in range(args.runs):
            order = list(trees) if run % 2 == 0 else list(trees)[::-1]
            for name in order:
                results[row][name].append(_measure(row, trees[name], common, scratch))
                value = results[row][name][-1]["value"]
                print(f"{row} run {run + 1}/{args.runs} {name}: {value:.2f}", file=sys.stderr)
    load_after = os.getloadavg()
    import torch

    print(
        f"CPU: {cpu_model()}, {os.cpu_count()} cores; torch {torch.__version__}; load average "
        f"before {load_before[0]:.2f} {load_before[1]:.2f}, after {load_after[0]:.2f} "
        f"{load_after[1]:.2f}"
    )
    first = {n: results[args.rows[0]][n][0]["module"] for n in trees}
    print(f"baseline: {baseline} (imports {first['baseline']})")
    print(f"new:      {tree} (imports {first['new']})")
    print(f"workload: {data} (cameras {CAMERAS}), {args.steps} steps per training")
    if "policy_run" in common:
        print(
            f"rollouts: {args.rollouts} x {args.rollout_seconds} s of {args.task} per worker, "
            f"policy {common['policy_run']}"
        )
    per = "CPU-time second of each worker" if args.clock == "process" else "wall second"
    print(f"{args.runs} runs each, alternating; median (range); rates per {per}")
    for row in args.rows:
        spec = ROWS[row]
        base = [r["value"] for r in results[row]["baseline"]]
        new = [r["value"] for r in results[row]["new"]]
        ratios = [n / b for n, b in zip(new, base, strict=True)]
        threads = results[row]["new"][0]["threads"]
        print(f"\n{row}: {spec.label} ({spec.unit}; threads per worker {threads})")
        print(f"  baseline  {', '.join(f'{v:.2f}' for v in base):30s} {_summary(base)}")
        print(f"  new       {', '.join(f'{v:.2f}' for v in new):30s} {_summary(new)}")
        print(f"  new/base  {', '.join(f'{v:.2f}' for v in ratios):30s} {_summary(ratios)}")
        if row == "profile":
            _print_profile(results[row])
            continue
        walls = {n: [r["wall_s"] for r in results[row][n]] for n in trees}
        print(
            "  wall s per run (set-up and warm-up included): "
            + "; ".join(f"{n} {_summary(w)}" for n, w in walls.items())
        )
    return {
        "cpu": cpu_model(),
        "load_before": load_before,
        "load_after": load_after,
        "results": results,
    }


def quality(args: argparse.Namespace, baseline: Path, tree: Path, scratch: Path) -> dict:
    """Validation-loss curves of both trees, same data and seeds."""
    data = _dataset(args, scratch)
    common = {
        "data": str(data),
        "cameras": sorted(CAMERAS),
        "steps": args.quality_steps,
        "warmup_steps": 0,
        "overrides": {"warmup_steps": min(300, args.quality_steps // 10)},
    }
    curves: dict[str, dict[int, list[dict]]] = {"baseline": {}, "new": {}}
    trees = {"baseline": baseline, "new": tree}
    # Every run at once, one thread each: a comparison of losses, not of speed.
    procs = {
        (name, seed): _start("train_1t", path, {**common, "seed": seed}, scratch, 0)
        for seed in args.seeds
        for name, path in trees.items()
    }
    for (name, seed), proc in procs.items():
        history = _collect(proc, trees[name])["history"]
        curves[name][seed] = [r for r in history if r.get("val_loss") is not None]
    print(f"CPU: {cpu_model()}; workload {data}, {args.quality_steps} steps")
    header = "  ".join(f"{n} s{s}" for n in curves for s in args.seeds)
    print(f"step   val_loss: {header}")
    first = curves["baseline"][args.seeds[0]]
    for i, record in enumerate(first):
        cells = [
            f"{curves[n][s][i]['val_loss']:.4f}" if i < len(curves[n][s]) else "-"
            for n in curves
            for s in args.seeds
        ]
        print(f"{record['step']:5d}  " + "  ".join(f"{c:>11s}" for c in cells))

    def val(name: str, seed: int) -> list[float]:
        return [float(r["val_loss"]) for r in curves[name][seed]]

    def rel(a: list[float], b: list[float]) -> float:
        """Median relative difference over the second half of two curves."""
        half = len(a) // 2
        return statistics.median(abs(x - y) / y for x, y in zip(a[half:], b[half:], strict=False))

    trees_gap = [rel(val("new", s), val("baseline", s)) for s in args.seeds]
    print(
        "second half of the curves, median relative difference: new vs baseline, same seed "
        + ", ".join(f"s{s} {100 * g:.1f} %" for s, g in zip(args.seeds, trees_gap, strict=True))
    )
    if len(args.seeds) > 1:
        a, b = args.seeds[:2]
        spread = [rel(val(n, b), val(n, a)) for n in curves]
        print(
            f"between seeds {a} and {b} (the noise): baseline {100 * spread[0]:.1f} %, "
            f"new {100 * spread[1]:.1f} %"
        )
    for name in curves:
        finals = ", ".join(f"s{s} {val(name, s)[-1]:.4f}" for s in args.seeds)
        print(f"final validation loss, {name}: {finals}")
    return {"curves": curves}


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="revision to compare to")
    parser.add_argument("--baseline-tree", type=Path, help="a checkout instead of --baseline")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout under test")
    parser.add_argument(
        "--new",
        help="a revision to test instead of --tree (unpacked like the baseline, so edits to "
        "the checkout during a long run cannot reach the workers)",
    )
    parser.add_argument("--rows", default="train,train_pair", help=f"of {sorted(ROWS)}")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--steps", type=int, default=200, help="training steps per run")
    parser.add_argument("--warmup-steps", type=int, default=20, help="steps left out of rates")
    parser.add_argument("--data", type=Path, help="recorded episodes (default: synthetic)")
    parser.add_argument(
        "--clock",
        choices=["wall", "process"],
        default="wall",
        help="rates per wall second (the figure) or per second of the worker's CPU time "
        "(1-thread rows: a check that load from other jobs does not skew; not samples/s)",
    )
    parser.add_argument("--task", default="nut_assembly", help="rollout rows' task")
    parser.add_argument("--rollouts", type=int, default=8, help="per rollout-row worker")
    parser.add_argument("--rollout-seconds", type=float, default=4.0, help="each one's limit")
    parser.add_argument("--record-episodes", type=int, default=2, help="per record-row worker")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--episode-steps", type=int, default=150)
    parser.add_argument("--quality", action="store_true", help="validation-loss curves")
    parser.add_argument("--quality-steps", type=int, default=600)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--json", type=Path, help="write all figures here")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        _worker(json.loads(args.worker))
        return 0
    args.rows = args.rows.split(",")
    unknown = [r for r in args.rows if r not in ROWS]
    if unknown:
        parser.error(f"unknown rows {unknown}; choose from {sorted(ROWS)}")
    args.seeds = [int(s) for s in args.seeds.split(",")]
    if args.runs < 1 or args.steps <= args.warmup_steps:
        parser.error("--runs must be >= 1 and --steps > --warmup-steps")
    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory(prefix="experiment_speed_") as tmp:
        scratch = Path(tmp)
        if args.baseline_tree is not None:
            baseline = args.baseline_tree.resolve()
        else:
            baseline = unpack_revision(args.baseline, scratch / "baseline")
        tree = args.tree.resolve()
        if args.new is not None:
            tree = unpack_revision(args.new, scratch / "new")
        run = quality if args.quality else compare
        figures = run(args, baseline, tree, scratch)
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
