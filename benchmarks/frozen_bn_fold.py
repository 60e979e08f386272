"""The paper ACT with its frozen batch norms folded into the convolutions, against the
same network with them as passes of their own, interleaved in one process.

Both sides are one model's weights (the unfolded side is the folded one with its
modules turned back into torchvision's ``Conv2d`` + ``FrozenBatchNorm2d``), so any
difference is the fold and, for queries, the channels-last layout that
``ACTPolicy`` gives a frozen-norm backbone in float32 (learning/act/frozen_bn.py,
learning/policy.py). Rounds alternate the two sides; each figure is the median over
rounds of the per-round ratio, so a machine whose speed drifts (a shared VM) is compared
with itself. Run: ``python benchmarks/frozen_bn_fold.py [--rounds 7] [--threads 2]``.
"""

from __future__ import annotations

import argparse
import copy
import logging
import time
from collections.abc import Callable

import numpy as np
import torch
from torch import nn
from torchvision.ops.misc import FrozenBatchNorm2d

from _common import cpu_model
from gelloforce.learning.act.config import preset
from gelloforce.learning.act.frozen_bn import ConvFrozenBN, FoldedFrozenBatchNorm2d
from gelloforce.learning.act.model import ACTModel, act_loss

CAMERAS = ("wrist", "scene")


def _unfolded(model: ACTModel) -> ACTModel:
    """A copy of ``model`` computing each frozen norm as its own pass (as before)."""
    plain = copy.deepcopy(model)
    for module in plain.modules():
        if isinstance(module, ConvFrozenBN):
            module.__class__ = nn.Conv2d
            del module.norm
        elif isinstance(module, FoldedFrozenBatchNorm2d):
            module.__class__ = FrozenBatchNorm2d
    return plain


def _median_ms(fn: Callable[[], object], calls: int) -> float:
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--size", default="240x320", help="camera image HxW")
    parser.add_argument("--queries", type=int, default=5, help="queries per side per round")
    parser.add_argument("--train-steps", type=int, default=2, help="steps per side per round")
    parser.add_argument("--batch", type=int, default=8)
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    torch.set_num_threads(args.threads)
    height, width = (int(v) for v in args.size.split("x"))
    config = preset("paper").model.replace(
        camera_names=CAMERAS, inputs="position+force", backbone_norm="frozen_bn"
    )
    torch.manual_seed(0)
    folded = ACTModel(config)
    plain = _unfolded(folded)
    query_folded = copy.deepcopy(folded).eval()
    assert query_folded.backbone is not None
    query_folded.backbone.to(memory_format=torch.channels_last)  # what ACTPolicy does
    query_plain = copy.deepcopy(plain).eval()

    g = torch.Generator().manual_seed(1)
    batch = args.batch
    qpos = torch.randn(batch, config.state_dim, generator=g)
    effort = torch.randn(batch, config.effort_dim, generator=g)
    images = torch.rand(batch, len(CAMERAS), 3, height, width, generator=g)
    actions = torch.randn(batch, config.chunk_size, config.action_dim, generator=g)
    is_pad = torch.zeros(batch, config.chunk_size, dtype=torch.bool)
    q1, e1, i1 = qpos[:1], effort[:1], images[:1]
    with torch.inference_mode():
        a, b = query_plain(q1, i1, e1).actions, query_folded(q1, i1, e1).actions
    deviation = float((a - b).abs().max() / a.abs().max())

    optimizers = {
        id(m): torch.optim.AdamW(m.parameters(), lr=1e-5, weight_decay=1e-4, fused=True)
        for m in (folded, plain)
    }

    def train_step(model: ACTModel) -> None:
        model.train()
        out = model(qpos, images, effort, actions, is_pad)
        loss = act_loss(out, actions, is_pad, config.kl_weight)["loss"]
        optimizer = optimizers[id(model)]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    def query(model: ACTModel) -> None:
        with torch.inference_mode():
            model(q1, i1, e1)

    print(f"CPU: {cpu_model()}, torch {torch.__version__}, {args.threads} threads")
    print(
        f"paper ACT, 2 cameras {args.size}, fp32; folded vs unfolded query output "
        f"deviates by {deviation:.1e} of its scale"
    )
    for fn in (lambda: query(query_plain), lambda: query(query_folded)):
        fn()
        fn()  # warm-up: first calls allocate
    train_step(plain)
    train_step(folded)
    rows: dict[str, list[float]] = {k: [] for k in ("q_plain", "q_fold", "t_plain", "t_fold")}
    for r in range(args.rounds):
        order = [(query_plain, "q_plain"), (query_folded, "q_fold")]
        for model, key in order if r % 2 == 0 else order[::-1]:
            rows[key].append(_median_ms(lambda m=model: query(m), args.queries))
        order = [(plain, "t_plain"), (folded, "t_fold")]
        for model, key in order if r % 2 == 0 else order[::-1]:
            ms = _median_ms(lambda m=model: train_step(m), args.train_steps)
            rows[key].append(1e3 * batch / ms)  # samples/s
        print(
            f"round {r + 1}: query {rows['q_plain'][-1]:.1f} -> {rows['q_fold'][-1]:.1f} ms, "
            f"training {rows['t_plain'][-1]:.2f} -> {rows['t_fold'][-1]:.2f} samples/s",
            flush=True,
        )
    q_ratio = np.asarray(rows["q_fold"]) / np.asarray(rows["q_plain"])
    t_ratio = np.asarray(rows["t_fold"]) / np.asarray(rows["t_plain"])
    print(
        f"query latency folded+channels-last / unfolded: x{np.median(q_ratio):.2f} "
        f"({q_ratio.min():.2f}-{q_ratio.max():.2f}); medians {np.median(rows['q_plain']):.1f} -> "
        f"{np.median(rows['q_fold']):.1f} ms"
    )
    print(
        f"training samples/s folded / unfolded: x{np.median(t_ratio):.2f} "
        f"({t_ratio.min():.2f}-{t_ratio.max():.2f}); medians {np.median(rows['t_plain']):.2f} -> "
        f"{np.median(rows['t_fold']):.2f}"
    )


if __name__ == "__main__":
    main()
