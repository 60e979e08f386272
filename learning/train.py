"""Train ACT on a directory of episodes: seeded split, normalisation, checkpoints, resume.

Resume is exact: the checkpoint holds the model, the optimiser, the torch RNG (dropout,
CVAE noise), the batch-sampling generator and the running loss window, all saved at a
step boundary, so on the CPU an interrupted-and-resumed run is bitwise the same as an
uninterrupted one. Ctrl-C saves a checkpoint at the last finished step before exiting.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gelloforce.episode.reader import list_episodes, list_invalid_episodes, recorded_rate_hz
from gelloforce.learning import checkpoint as ckpt
from gelloforce.learning.act.backbone import resolve_norm
from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.act.model import ACTModel, act_loss
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.act.precision import autocast, resolve_precision
from gelloforce.learning.dataset import ChunkDataset, compute_stats
from gelloforce.learning.plot import plot_loss_curve
from gelloforce.learning.progress import ProgressLog
from gelloforce.learning.seeding import deterministic, resolve_device
from gelloforce.learning.split import split_episodes, trainable_episodes
from gelloforce.learning.train_config import TrainConfig
from gelloforce.learning.train_state import HistoryRecord, LossWindow, TrainState

log = logging.getLogger(__name__)

ProgressCallback = Callable[[dict[str, object]], None]
CONFIG_NAME = "config.json"
NORM_NAME = "normalization.json"
PLOT_NAME = "loss_curve.png"
#: The loss curve is redrawn at a checkpoint at most this often, and at the end: drawn at
#: every checkpoint, matplotlib took 2 % of a cpu-preset run (issue 27).
PLOT_EVERY_S = 60.0


@dataclass(frozen=True)
class TrainResult:
    run_dir: Path
    step: int
    best_val_loss: float
    history: list[HistoryRecord]
    policy_path: Path


class RunExistsError(FileExistsError):
    """The run directory already holds a run and resume was not requested."""


@torch.no_grad()
def evaluate(
    model: ACTModel, data: ChunkDataset, indices: np.ndarray, batch_size: int, device: torch.device
) -> dict[str, float]:
    """Validation loss with z = posterior mean: deterministic, consumes no RNG."""
    model.eval()
    totals = {"loss": 0.0, "l1": 0.0, "kl": 0.0}
    for start in range(0, len(indices), batch_size):
        chunk = indices[start : start + batch_size]
        batch = data.batch(chunk, device)
        out = model(
            batch["qpos"],
            batch["images"],
            batch["effort"],
            batch["actions"],
            batch["is_pad"],
            sample_latent=False,
            env_state=batch.get("env_state"),
        )
        losses = act_loss(out, batch["actions"], batch["is_pad"], model.config.kl_weight)
        for key in totals:
            totals[key] += float(losses[key]) * len(chunk)
    return {key: value / len(indices) for key, value in totals.items()}


def _recorded_cameras(paths: list[str]) -> dict[str, list[int]]:
    """Camera name -> [H, W] of the episodes (as their metadata records them)."""
    from gelloforce.episode import load_episode

    if not paths:
        return {}
    cameras = load_episode(paths[0], load_images=False).metadata.get("cameras", {})
    return {name: [int(hw[0]), int(hw[1])] for name, hw in cameras.items()}


def _check_resume(payload: dict[str, Any], train_cfg: TrainConfig, model_cfg: ACTConfig) -> None:
    saved_model = ACTConfig.from_dict(payload["model_config"])
    if saved_model != model_cfg:
        mine, theirs = model_cfg.to_dict(), saved_model.to_dict()
        diff = [k for k in mine if mine[k] != theirs[k]]
        raise ValueError(f"cannot resume: model settings differ from the saved run: {diff}")
    saved_train = TrainConfig(**payload["train_config"])
    diff = train_cfg.differences(saved_train)
    if diff:
        raise ValueError(f"cannot resume: training settings differ from the saved run: {diff}")
    if train_cfg.steps < payload["step"]:
        raise ValueError(
            f"cannot resume to {train_cfg.steps} steps: the run is already at {payload['step']}"
        )


class InvalidEpisodesError(ValueError):
    """Episode files in the data folder are not finished episodes; the message names them."""


def _refuse_invalid_episodes(train_cfg: TrainConfig) -> None:
    """Stop before training when an episode file cannot be read or was never finished:
    ``list_episodes`` leaves such files out with only a log line, and a dataset that
    shrank unseen trains a different policy than the one its folder describes."""
    invalid = list_invalid_episodes(train_cfg.data_dir)
    if not invalid:
        return
    if train_cfg.skip_invalid_episodes:
        log.warning(
            "leaving out %d episode file(s) that are not finished episodes: %s",
            len(invalid),
            ", ".join(p.name for p in invalid),
        )
        return
    names = ", ".join(p.name for p in invalid[:5]) + (" ..." if len(invalid) > 5 else "")
    raise InvalidEpisodesError(
        f"{len(invalid)} episode file(s) in {train_cfg.data_dir} are not finished episodes "
        f"(unreadable, or without the completion marker): {names}. Training on the rest "
        "would shrink the dataset unseen: restore them from a copy, move them out, or "
        "pass --skip-invalid-episodes (`gelloforce dataset info` lists them)"
    )


def train(
    train_cfg: TrainConfig,
    model_cfg: ACTConfig,
    *,
    resume: bool = False,
    on_progress: ProgressCallback | None = None,
) -> TrainResult:
    """Train (or resume) a run; returns where the policy is.

    ``model_cfg.camera_names`` must name cameras present in every episode.
    ``on_progress`` gets each progress record (the same as progress.jsonl); raising
    KeyboardInterrupt from it interrupts the run like Ctrl-C (checkpoint, then re-raise).

    Raises:
        RunExistsError: ``out_dir`` holds a run and ``resume`` is False.
        FileNotFoundError: no data, or ``resume`` without a checkpoint.
        ValueError: incompatible data or a resume with different settings.
    """
    called_at = time.monotonic()  # the cost of this call includes loading the data
    run_dir = Path(train_cfg.out_dir)
    checkpoint_file = run_dir / ckpt.CHECKPOINT_NAME
    payload: dict[str, Any] | None = None
    # Decide "auto" now, so the saved config says which layers the weights belong to.
    model_cfg = model_cfg.replace(
        backbone_norm=resolve_norm(model_cfg.backbone_norm, model_cfg.pretrained_backbone_path)
    )
    if resume:
        payload = ckpt.load(checkpoint_file)
        _check_resume(payload, train_cfg, model_cfg)
    elif checkpoint_file.exists() or (run_dir / CONFIG_NAME).exists():
        raise RunExistsError(f"{run_dir} already holds a run; resume it or choose another --out")
    device = resolve_device(train_cfg.device)

    if payload is None:
        _refuse_invalid_episodes(train_cfg)
        everything = list_episodes(train_cfg.data_dir)
        episodes = trainable_episodes(train_cfg.data_dir, train_cfg.successful_only)
        left_out = [p for p in everything if p not in episodes]
        if left_out:
            log.info(
                "leaving out %d unsuccessful episode(s) of %d: %s",
                len(left_out),
                len(everything),
                ", ".join(p.name for p in left_out[:5]),
            )
        train_paths, val_paths = split_episodes(episodes, train_cfg.seed, train_cfg.val_fraction)
        rate_hz = recorded_rate_hz(train_paths + val_paths)  # before any work: may refuse
        stats = compute_stats(train_paths, model_cfg)
    else:
        train_paths = [Path(p) for p in payload["split"]["train"]]
        val_paths = [Path(p) for p in payload["split"]["val"]]
        stats = NormStats.from_dict(payload["norm_stats"])
        rate_hz = None  # the run's config.json, written when it began, has it
    train_data = ChunkDataset(
        train_paths, model_cfg, stats, max_preload_bytes=train_cfg.max_preload_bytes
    )
    val_data = ChunkDataset(
        val_paths, model_cfg, stats, max_preload_bytes=train_cfg.max_preload_bytes
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    split = {"train": [str(p) for p in train_paths], "val": [str(p) for p in val_paths]}

    with deterministic(train_cfg.seed, device):
        try:
            return _run(
                train_cfg,
                model_cfg,
                payload,
                stats,
                train_data,
                val_data,
                split,
                rate_hz,
                device,
                on_progress,
                called_at,
            )
        finally:
            train_data.close()
            val_data.close()


def _run(
    train_cfg: TrainConfig,
    model_cfg: ACTConfig,
    payload: dict[str, Any] | None,
    stats: NormStats,
    train_data: ChunkDataset,
    val_data: ChunkDataset,
    split: dict[str, list[str]],
    rate_hz: float | None,
    device: torch.device,
    on_progress: ProgressCallback | None,
    called_at: float,
) -> TrainResult:
    """The training loop: steps, validation, logs and files (the state is a TrainState).

    Seconds in progress.jsonl: ``setup_s`` on ``start`` (loading and preloading the data,
    building the model, before the first step), ``elapsed_s`` on each step (the loop),
    ``wall_s`` on ``done`` / ``interrupted`` (the whole call, final save included), so
    ``learning.stage_times.training_seconds`` counts what the stage cost, not the loop
    alone."""
    run_dir = Path(train_cfg.out_dir)
    state = TrainState.new(model_cfg, train_cfg, device)
    base_lrs = [group["lr"] for group in state.optimizer.param_groups]
    precision = resolve_precision(train_cfg.precision, device)
    val_rng = np.random.default_rng(train_cfg.seed)
    val_indices = np.sort(
        val_rng.choice(len(val_data), min(train_cfg.val_samples, len(val_data)), replace=False)
    )
    if payload is not None:
        state.restore(payload, device)
    else:
        (run_dir / CONFIG_NAME).write_text(
            json.dumps(
                {
                    "model": model_cfg.to_dict(),
                    "train": train_cfg.to_dict(),
                    "split": split,
                    # The run says what it was trained on, so it can be rolled out where
                    # its training data is not (another node of a cluster, a robot).
                    "cameras": _recorded_cameras(split["train"] + split["val"]),
                    # ...and at which rate its action chunks were recorded, so that
                    # rollouts run their loop at it (learning.evaluate.trained_rate_hz).
                    "rate_hz": rate_hz,
                },
                indent=2,
            )
        )
        (run_dir / NORM_NAME).write_text(json.dumps(stats.to_dict(), indent=2))

    def save_checkpoint() -> None:
        checkpoint = state.checkpoint(
            model_cfg=model_cfg, train_cfg=train_cfg, stats=stats, split=split, device=device
        )
        ckpt.save_atomic(checkpoint, run_dir / ckpt.CHECKPOINT_NAME)

    progress = ProgressLog(run_dir, resume_step=state.step if payload is not None else None)

    def emit(event: str, **fields: object) -> None:
        progress.write(event, **fields)
        if on_progress is not None:
            on_progress({"event": event, **fields})

    total = train_cfg.steps
    start_step = state.step
    emit(
        "start",
        step=state.step,
        total_steps=total,
        device=str(device),
        precision=precision,
        resumed=payload is not None,
        train_episodes=len(train_data.paths),
        val_episodes=len(val_data.paths),
        train_samples=len(train_data),
        backbone_weights=state.model.backbone_weights_path,
        setup_s=time.monotonic() - called_at,
    )
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        initial=state.step,
        desc="train",
        unit="step",
        disable=not train_cfg.progress_bar,
        dynamic_ncols=True,
    )
    t0 = time.monotonic()
    plotted = -float("inf")
    try:
        while state.step < total:
            _train_step(state, train_data, train_cfg, base_lrs, precision, device)
            step = state.step
            bar.update(1)

            record: HistoryRecord | None = None
            if step % train_cfg.val_every_steps == 0 or step == total:
                val = evaluate(state.model, val_data, val_indices, train_cfg.batch_size, device)
                record = {"val_loss": val["loss"], "val_l1": val["l1"]}
                if val["loss"] < state.best_val_loss:
                    state.best_val_loss = val["loss"]
                    ckpt.save_atomic(
                        state.policy(stats, state.best_val_loss, precision),
                        run_dir / ckpt.BEST_POLICY_NAME,
                    )
            if record is not None or step % train_cfg.log_every_steps == 0:
                elapsed = time.monotonic() - t0
                rate = (step - start_step) / elapsed if elapsed > 0 else 0.0
                record = {"step": step, **state.window.means(), "val_loss": None, **(record or {})}
                state.history.append(record)
                state.window = LossWindow()
                bar.set_postfix(loss=f"{record['loss']:.4f}")
                emit(
                    "step",
                    **record,
                    total_steps=total,
                    elapsed_s=elapsed,
                    eta_s=(total - step) / rate if rate > 0 else None,
                    samples_per_s=rate * train_cfg.batch_size,
                )
            if train_cfg.snapshot_every_steps and step % train_cfg.snapshot_every_steps == 0:
                (run_dir / ckpt.SNAPSHOT_DIR).mkdir(exist_ok=True)
                ckpt.save_atomic(
                    state.policy(stats, float("nan"), precision),
                    run_dir / ckpt.SNAPSHOT_DIR / ckpt.snapshot_name(step),
                )
            if step % train_cfg.checkpoint_every_steps == 0 or step == total:
                save_checkpoint()
                if step == total or time.monotonic() - plotted >= PLOT_EVERY_S:
                    plot_loss_curve(state.history, run_dir / PLOT_NAME)
                    plotted = time.monotonic()
        last_val = next(
            (v for r in reversed(state.history) if (v := r.get("val_loss")) is not None),
            float("nan"),
        )
        ckpt.save_atomic(state.policy(stats, last_val, precision), run_dir / ckpt.LAST_POLICY_NAME)
        policy = ckpt.policy_path(run_dir)
        emit(
            "done",
            step=state.step,
            best_val_loss=state.best_val_loss,
            policy=str(policy),
            wall_s=time.monotonic() - called_at,
        )
    except KeyboardInterrupt:
        save_checkpoint()
        emit("interrupted", step=state.step, wall_s=time.monotonic() - called_at)
        raise
    finally:
        bar.close()
        progress.close()
    return TrainResult(run_dir, state.step, state.best_val_loss, state.history, policy)


def _train_step(
    state: TrainState,
    data: ChunkDataset,
    cfg: TrainConfig,
    base_lrs: list[float],
    precision: str,
    device: torch.device,
) -> dict[str, torch.Tensor]:
    """One optimiser step on a batch drawn by the state's sampler; adds to its window."""
    indices = torch.randint(len(data), (cfg.batch_size,), generator=state.sampler)
    # Shifted on the uint8 frames: the same draws and pixels as random_shift afterwards.
    batch = data.batch(indices, device, shift_px=cfg.augment_shift_px)
    model = state.model
    model.train()
    with autocast(device, precision):
        out = model(
            batch["qpos"],
            batch["images"],
            batch["effort"],
            batch["actions"],
            batch["is_pad"],
            env_state=batch.get("env_state"),
        )
    losses = act_loss(out, batch["actions"], batch["is_pad"], model.config.kl_weight)
    state.optimizer.zero_grad(set_to_none=True)
    losses["loss"].backward()  # type: ignore[no-untyped-call]
    factor = cfg.lr_factor(state.step)
    for group, base_lr in zip(state.optimizer.param_groups, base_lrs, strict=True):
        group["lr"] = base_lr * factor
    state.optimizer.step()
    state.step += 1
    state.window.add(losses)
    return losses
