"""Print ACT training throughput (samples/s) and per-step inference latency.

Small preset: one 24x32 camera; paper preset: two cameras at 240x320. Inference runs
through ACTPolicy.act, temporal ensembling included (a model query every step). Uses
CUDA when available, else the CPU. Run: ``python benchmarks/act_speed.py [--threads N]``;
``--data`` compares the training data paths (per-sample loop vs contiguous tensors).
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np
import torch

from learning.act.config import preset
from learning.act.model import ACTModel, act_loss
from learning.act.normalization import NormStats
from learning.policy import ACTPolicy
from learning.seeding import resolve_device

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

    from learning.dataset import ChunkDataset, compute_stats
    from learning.episode.synthetic import write_synthetic_dataset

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
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.data:
        bench_data(episodes=20, steps=300, batch=8, repeats=200)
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
