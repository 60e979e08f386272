"""`gelloforce train`: train an ACT policy on recorded episodes (see docs/learning.md)."""

from __future__ import annotations

import argparse
import logging
from typing import Any

EPILOG = """\
examples:
  gelloforce train --data data/nut --inputs position+force --seed 0 --out runs/nut_pf_s0
  gelloforce train --data data/nut --inputs position --preset small --steps 200 --out runs/quick
  gelloforce train --data data/nut --inputs position+force --seed 0 --out runs/nut_pf_s0 --resume

The run directory gets config.json, normalization.json, checkpoint_last.pt (resume),
policy_best.pt / policy_last.pt (deploy), progress.jsonl (one JSON object per line) and
loss_curve.png.
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gelloforce.learning.act.config import DEFAULT_PRESET, FORCE_MODES, INPUTS, PRESETS
    from gelloforce.learning.train_config import TrainConfig

    parser = subparsers.add_parser(
        "train",
        help="train an ACT policy on a directory of episodes",
        description="Train ACT (CVAE transformer, ResNet18) with position or position+force "
        "inputs. The paper's split: 3 of every 25 episodes are held out for validation.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--data", required=True, help="directory of episode_*.hdf5 files")
    parser.add_argument("--out", required=True, help="run directory to create (or resume)")
    parser.add_argument("--inputs", choices=INPUTS, default="position+force")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=DEFAULT_PRESET,
        help="cpu: this project's CPU recipe; paper: ACT's own network, for a GPU "
        "(default: %(default)s)",
    )
    parser.add_argument("--steps", type=int, help="optimiser steps (default: the preset's)")
    parser.add_argument("--batch-size", type=int, help="default: the preset's")
    parser.add_argument("--lr", type=float, help="default: the preset's")
    parser.add_argument(
        "--force-mode",
        choices=FORCE_MODES,
        default="token",
        help="how tau_ext enters the model (default: its own token)",
    )
    parser.add_argument("--cameras", help="comma-separated cameras (default: all in the data)")
    parser.add_argument(
        "--env-state",
        action="store_true",
        help="diagnostic learner: read the recorded object poses instead of any camera",
    )
    parser.add_argument(
        "--augment-shift", type=int, help="random-shift augmentation, +- px (default: preset's)"
    )
    parser.add_argument("--device", default="auto", help="cpu, cuda or auto (default)")
    parser.add_argument(
        "--precision",
        choices=["fp32", "bf16", "auto"],
        help="fp32, bf16 autocast, or auto: bf16 where the hardware has bf16 units "
        "(default: the preset's)",
    )
    parser.add_argument(
        "--lr-schedule", choices=["constant", "cosine"], help="default: the preset's"
    )
    parser.add_argument("--warmup-steps", type=int, help="cosine: linear warm-up steps")
    parser.add_argument(
        "--backbone-weights",
        help="ImageNet resnet18 .pth (default: torchvision's cache if present)",
    )
    parser.add_argument(
        "--val-every",
        type=int,
        default=TrainConfig.val_every_steps,
        help="steps between validations",
    )
    parser.add_argument("--checkpoint-every", type=int, default=TrainConfig.checkpoint_every_steps)
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument(
        "--skip-invalid-episodes",
        action="store_true",
        help="train on the finished episodes even if some episode files are unreadable or "
        "unfinished (default: refuse, naming them)",
    )
    parser.add_argument("--no-progress-bar", action="store_true")
    parser.set_defaults(func=run_train)


def _cameras(args: argparse.Namespace) -> tuple[str, ...]:
    from gelloforce.app.cli import CommandError
    from gelloforce.episode import dataset_info

    info = dataset_info(args.data)
    if info.num_episodes == 0:
        raise CommandError(f"no finished episodes in {args.data}")
    if args.cameras:
        cameras = tuple(c.strip() for c in args.cameras.split(",") if c.strip())
        unknown = set(cameras) - set(info.cameras)
        if unknown:
            raise CommandError(
                f"cameras {sorted(unknown)} not in the data ({sorted(info.cameras)})"
            )
        return cameras
    if not info.cameras:
        raise CommandError("the episodes have no camera images; ACT needs at least one camera")
    return tuple(sorted(info.cameras))


def run_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gelloforce.app.cli import CommandError
    from gelloforce.learning.act.config import preset
    from gelloforce.learning.train import RunExistsError, train
    from gelloforce.learning.train_config import TrainConfig

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if not Path(args.data).is_dir():
        raise CommandError(f"data directory {args.data} does not exist")
    chosen = preset(args.preset)
    overrides: dict[str, Any] = chosen.overrides_for(args.steps)
    for name, value in (
        ("batch_size", args.batch_size),
        ("lr", args.lr),
        ("augment_shift_px", args.augment_shift),
        ("precision", args.precision),
        ("lr_schedule", args.lr_schedule),
        ("warmup_steps", args.warmup_steps),
    ):
        if value is not None:
            overrides[name] = value
    if args.lr is not None:
        overrides["lr_backbone"] = args.lr
    try:
        if args.env_state:
            from gelloforce.learning.stages import env_state_width

            observation: dict[str, Any] = {
                "camera_names": (),
                "env_state_dim": env_state_width(Path(args.data)),
            }
        else:
            observation = {"camera_names": _cameras(args)}
        model_cfg = chosen.model.replace(
            inputs=args.inputs,
            force_mode=args.force_mode,
            pretrained_backbone_path=args.backbone_weights,
            **observation,
        )
        train_cfg = TrainConfig(
            data_dir=args.data,
            out_dir=args.out,
            seed=args.seed,
            device=args.device,
            val_every_steps=args.val_every,
            checkpoint_every_steps=args.checkpoint_every,
            progress_bar=not args.no_progress_bar,
            skip_invalid_episodes=args.skip_invalid_episodes,
            **overrides,
        )
        result = train(train_cfg, model_cfg, resume=args.resume)
    except RunExistsError as exc:
        raise CommandError(f"{exc} (add --resume)") from exc
    except (ValueError, FileNotFoundError) as exc:
        raise CommandError(str(exc)) from exc
    print(f"trained {result.step} steps; best validation loss {result.best_val_loss:.4f}")
    print(f"policy: {result.policy_path}")
    return 0
