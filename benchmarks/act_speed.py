"""Print ACT training throughput (samples/s) and per-step inference latency.

Small preset: one 24x32 camera; paper preset: two cameras at 240x320. Inference runs
through ACTPolicy.act, temporal ensembling included (a model query every step). Uses
CUDA when available, else the CPU. Run: ``python benchmarks/act_speed.py [--threads N]``;
``--data`` compares the training data paths (per-sample loop vs contiguous tensors);
``--against lerobot`` times gelloforce's ACT and LeRobot's side by side, alternating, at
the paper configuration and at 96x128 (LeRobot from ``benchmarks/install_lerobot.sh``;
without it our figures alone); ``--profile`` prints where a training step's time goes.
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable

import numpy as np
import torch

from gelloforce.learning.act.config import preset
from gelloforce.learning.act.model import ACTModel, act_loss
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.policy import ACTPolicy
from gelloforce.learning.seeding import resolve_device

CASES = {
    "small": {"cameras": ("top",), "image_hw": (24, 32), "batch": 8},
    "paper": {"cameras": ("top", "wrist"), "image_hw": (240, 320), "batch": 8},
}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench(name: str, device: torch.device, train_steps: int, infer_steps: int) -> None:
    case = CASES[name]
    config = preset(name).model.replace(camera_names=case["cameras"])
    torch.manual_seed(0)
    model = ACTModel(config).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-5)
    batch, k = case["batch"], config.chunk_size
    height, width = case["image_hw"]
    cams = len(case["cameras"])
    x = {
        "qpos": torch.randn(batch, config.state_dim, device=device),
        "images": torch.rand(batch, cams, 3, height, width, device=device),
        "effort": torch.randn(batch, config.effort_dim, device=device),
        "actions": torch.randn(batch, k, config.action_dim, device=device),
        "is_pad": torch.zeros(batch, k, dtype=torch.bool, device=device),
    }

    def train_step() -> None:
        out = model(x["qpos"], x["images"], x["effort"], x["actions"], x["is_pad"])
        loss = act_loss(out, x["actions"], x["is_pad"], config.kl_weight)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    model.train()
    train_step()  # warm-up
    _sync(device)
    start = time.perf_counter()
    for _ in range(train_steps):
        train_step()
    _sync(device)
    train_s = time.perf_counter() - start

    rng = np.random.default_rng(0)
    stats = NormStats.from_arrays(
        {
            "qpos": [rng.normal(size=(10, config.state_dim))],
            "effort": [rng.normal(size=(10, config.effort_dim))],
            "action": [rng.normal(size=(10, config.action_dim))],
        }
    )
    policy = ACTPolicy(model, stats, execution="temporal_ensembling")
    images = {c: rng.integers(0, 255, (height, width, 3), dtype=np.uint8) for c in case["cameras"]}
    qpos, tau = np.zeros(config.state_dim), np.zeros(config.effort_dim)
    policy.reset()
    policy.act(qpos, images, tau)  # warm-up
    latencies = []
    for _ in range(infer_steps):
        start = time.perf_counter()
        policy.act(qpos, images, tau)
        _sync(device)
        latencies.append(time.perf_counter() - start)
    lat_ms = 1e3 * np.asarray(latencies)
    params = sum(p.numel() for p in model.parameters()) / 1e6
    print(
        f"{name:6s} {device.type:4s} cams={cams} {height}x{width} params={params:.1f}M "
        f"train {batch * train_steps / train_s:8.1f} samples/s (batch {batch}) | "
        f"act() p50 {np.median(lat_ms):7.2f} ms  p90 {np.percentile(lat_ms, 90):7.2f} ms"
    )


def bench_data(episodes: int, steps: int, batch: int, repeats: int) -> None:
    """Samples/s of the two data paths on the same synthetic dataset, in this process:
    the first (a Python loop per sample: ``batch_per_sample``) and the contiguous one
    (``batch``). Two 48x64 cameras, chunk 50, the small preset's shapes."""
    import tempfile
    from pathlib import Path

    from gelloforce.episode.synthetic import write_synthetic_dataset
    from gelloforce.learning.dataset import ChunkDataset, compute_stats

    with tempfile.TemporaryDirectory() as tmp:
        paths = write_synthetic_dataset(
            Path(tmp), episodes, num_steps=steps, cameras=("wrist", "scene"), image_hw=(48, 64)
        )
        config = preset("small").model.replace(camera_names=("scene", "wrist"))
        data = ChunkDataset(paths, config, compute_stats(paths, config))
        generator = torch.Generator().manual_seed(0)
        device = torch.device("cpu")
        rates: dict[str, list[float]] = {"per_sample": [], "contiguous": []}
        for _ in range(3):  # alternate, so load changes hit both alike
            for name, make in (("per_sample", data.batch_per_sample), ("contiguous", data.batch)):
                start = time.perf_counter()
                for _ in range(repeats):
                    make(torch.randint(len(data), (batch,), generator=generator), device)
                rates[name].append(batch * repeats / (time.perf_counter() - start))
        data.close()
    old, new = np.median(rates["per_sample"]), np.median(rates["contiguous"])
    print(
        f"data path ({episodes} episodes x {steps} steps, 2 cams 48x64, chunk 50, batch {batch}): "
        f"per-sample {old:9.0f} samples/s  contiguous {new:9.0f} samples/s  "
        f"ratio {new / old:5.1f}x (medians of 3 alternating runs: "
        f"{', '.join(f'{r:.0f}' for r in rates['per_sample'])} vs "
        f"{', '.join(f'{r:.0f}' for r in rates['contiguous'])})"
    )


def _pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q))


def bench_against(
    sizes: list[tuple[int, int]],
    pairs: int,
    train_steps: int,
    infer_steps: int,
    precisions: tuple[str, ...],
) -> None:
    """gelloforce (at each precision) and LeRobot, alternating within each pair."""
    from _act_sides import (
        gelloforce_side,
        lerobot_available,
        lerobot_side,
        time_inference,
        time_training,
    )

    from gelloforce.learning.act.precision import resolve_precision

    have_lerobot = lerobot_available()
    if not have_lerobot:
        print("LeRobot is not installed (benchmarks/install_lerobot.sh): our figures alone")
    for hw in sizes:
        sides = [gelloforce_side(hw, resolve_precision(p, "cpu")) for p in precisions]
        if have_lerobot:
            sides.append(lerobot_side(hw))
        params = {side.name: side.parameters for side in sides}
        print(f"\n== 2 cameras {hw[0]}x{hw[1]}, batch 8, parameters {params}")
        train: dict[str, list[float]] = {side.name: [] for side in sides}
        infer: dict[str, list[np.ndarray]] = {side.name: [] for side in sides}
        for pair in range(pairs):
            order = sides if pair % 2 == 0 else sides[::-1]  # alternate who goes first
            for side in order:
                train[side.name].append(time_training(side, train_steps))
                infer[side.name].append(time_inference(side, infer_steps))
        for side in sides:
            rates = ", ".join(f"{r:.2f}" for r in train[side.name])
            p50 = [float(np.median(lat)) for lat in infer[side.name]]
            p90 = [_pct(lat, 90) for lat in infer[side.name]]
            print(
                f"{side.name:18s} train samples/s {rates:24s} | act() p50 ms "
                f"{', '.join(f'{v:.1f}' for v in p50):20s} p90 ms "
                f"{', '.join(f'{v:.1f}' for v in p90)}"
            )
        if have_lerobot:
            for side in sides[:-1]:
                train_ratio = [
                    a / b for a, b in zip(train[side.name], train["lerobot"], strict=True)
                ]
                lat_ratio = [
                    float(np.median(a)) / float(np.median(b))
                    for a, b in zip(infer[side.name], infer["lerobot"], strict=True)
                ]
                print(
                    f"{side.name} / lerobot: training x{np.median(train_ratio):.2f} "
                    f"({', '.join(f'{r:.2f}' for r in train_ratio)}), inference p50 "
                    f"x{np.median(lat_ratio):.2f} ({', '.join(f'{r:.2f}' for r in lat_ratio)})"
                )


def profile_stages(hw: tuple[int, int], precision: str, repeats: int) -> None:
    """Forward + backward of each stage of the paper model on its real input shapes,
    timed in isolation (median of ``repeats``), beside a whole training step."""
    from _act_sides import BATCH, CAMERAS, CHUNK, gelloforce_side

    from gelloforce.learning.act.config import preset as get_preset
    from gelloforce.learning.act.precision import autocast, resolve_precision

    precision = resolve_precision(precision, "cpu")
    config = get_preset("paper").model.replace(
        camera_names=CAMERAS, inputs="position+force", backbone_norm="frozen_bn"
    )
    torch.manual_seed(0)
    model = ACTModel(config).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-5, fused=True)
    height, width = hw
    images = torch.rand(BATCH * len(CAMERAS), 3, height, width)
    qpos = torch.randn(BATCH, config.state_dim)
    actions = torch.randn(BATCH, CHUNK, config.action_dim)
    is_pad = torch.zeros(BATCH, CHUNK, dtype=torch.bool)
    with torch.no_grad():
        feat = model.input_proj(model.backbone(images))
    tokens = 3 + feat.shape[2] * feat.shape[3] * len(CAMERAS)
    dim = config.hidden_dim

    def backbone() -> torch.Tensor:
        return model.input_proj(model.backbone(images)).float().sum()

    def cvae() -> torch.Tensor:
        mu, logvar = model._encode_style(qpos, actions, is_pad)
        return mu.float().sum() + logvar.float().sum()

    memory_in = torch.randn(BATCH, tokens, dim, requires_grad=True)
    pos = torch.randn(BATCH, tokens, dim)

    def encoder() -> torch.Tensor:
        return model.encoder(memory_in, pos).float().sum()

    query_pos = model.query_embed.weight.unsqueeze(0).expand(BATCH, -1, -1)

    def decoder() -> torch.Tensor:
        hidden = model.decoder(torch.zeros_like(query_pos), memory_in, pos, query_pos)
        return model.action_head(hidden).float().sum()

    def timed(fn: Callable[[], None]) -> float:
        fn()
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            samples.append(time.perf_counter() - start)
        return 1e3 * float(np.median(samples))

    def fwd_bwd(stage: Callable[[], torch.Tensor]) -> Callable[[], None]:
        def run() -> None:
            with autocast("cpu", precision):
                out = stage()
            out.backward()
            model.zero_grad(set_to_none=True)

        return run

    pred = torch.randn(BATCH, CHUNK, config.action_dim, requires_grad=True)
    mu = torch.randn(BATCH, config.latent_dim, requires_grad=True)

    def loss() -> None:
        from gelloforce.learning.act.model import ACTOutput

        act_loss(ACTOutput(pred, mu, mu), actions, is_pad, config.kl_weight)["loss"].backward()

    def optim() -> None:
        for p in model.parameters():  # the stages above leave no gradients behind
            if p.grad is None:
                p.grad = torch.full_like(p, 1e-3)
        optimizer.step()

    stages = {
        f"backbone ({BATCH}x{len(CAMERAS)} images)": timed(fwd_bwd(backbone)),
        "CVAE encoder": timed(fwd_bwd(cvae)),
        f"encoder ({tokens} tokens)": timed(fwd_bwd(encoder)),
        "decoder + head": timed(fwd_bwd(decoder)),
        "loss": timed(loss),
        "optimizer (AdamW, fused)": timed(optim),
    }
    side = gelloforce_side(hw, precision)
    whole = timed(side.train_step)
    print(f"\n== profile, paper model, 2 cameras {height}x{width}, batch {BATCH}, {precision}")
    total = sum(stages.values())
    for name, ms in stages.items():
        print(f"  {name:32s} {ms:8.1f} ms  {100 * ms / total:5.1f} %")
    print(f"  {'sum of stages':32s} {total:8.1f} ms;  whole training step {whole:.1f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--data", action="store_true", help="only compare the two data paths (no model)"
    )
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--presets", default="small,paper")
    parser.add_argument("--train-steps", type=int, default=None)
    parser.add_argument("--infer-steps", type=int, default=None)
    parser.add_argument(
        "--against", choices=["lerobot"], help="side-by-side with another implementation"
    )
    parser.add_argument("--pairs", type=int, default=3, help="alternating runs (--against)")
    parser.add_argument(
        "--sizes", default="240x320,96x128", help="image sizes for --against / --profile"
    )
    parser.add_argument(
        "--precisions", default="auto,fp32", help="our precisions to time (--against)"
    )
    parser.add_argument("--profile", action="store_true", help="per-stage training profile")
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.data:
        bench_data(episodes=20, steps=300, batch=8, repeats=200)
        return
    sizes = [tuple(int(v) for v in size.split("x")) for size in args.sizes.split(",")]
    if args.profile or args.against:
        print(f"torch threads {torch.get_num_threads()}, torch {torch.__version__}, CPU")
    if args.profile:
        for hw in sizes:
            for precision in ("fp32", "bf16"):
                profile_stages(hw, precision, repeats=3)
    if args.against:
        bench_against(
            sizes,
            args.pairs,
            args.train_steps or 4,
            args.infer_steps or 20,
            tuple(args.precisions.split(",")),
        )
    if args.profile or args.against:
        return
    device = resolve_device(args.device)
    print(f"device {device}, torch threads {torch.get_num_threads()}, torch {torch.__version__}")
    for name in args.presets.split(","):
        fast = name == "small" or device.type == "cuda"
        bench(
            name,
            device,
            args.train_steps or (20 if fast else 3),
            args.infer_steps or (50 if fast else 10),
        )


if __name__ == "__main__":
    main()
