"""The speed-ups of ACT keep its results: fused AdamW, the ring-buffer ensembler, the
inference path and bf16 autocast against the plain float32 path (issue "ACT faster than
LeRobot's"); and the learning-rate schedule is a pure function of the step, so resume
stays exact with it."""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest
import torch

from gelloforce.learning import checkpoint as ckpt
from gelloforce.learning.act.config import preset
from gelloforce.learning.act.ensembling import TemporalEnsembler
from gelloforce.learning.act.model import ACTModel, act_loss
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.act.precision import autocast, resolve_precision
from gelloforce.learning.policy import ACTPolicy
from gelloforce.learning.train import train
from gelloforce.learning.train_config import TrainConfig

MODEL = preset("small").model.replace(
    inputs="position+force", camera_names=("top",), backbone_norm="group"
)


def _batch(config, seed: int = 0, hw: tuple[int, int] = (24, 32)) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    batch = 4
    return {
        "qpos": torch.randn(batch, config.state_dim, generator=g),
        "images": torch.rand(batch, len(config.camera_names), 3, *hw, generator=g),
        "effort": torch.randn(batch, config.effort_dim, generator=g),
        "actions": torch.randn(batch, config.chunk_size, config.action_dim, generator=g),
        "is_pad": torch.zeros(batch, config.chunk_size, dtype=torch.bool),
    }


def _one_step(fused: bool) -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    model = ACTModel(MODEL).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4, fused=fused)
    x = _batch(MODEL)
    for _ in range(3):
        torch.manual_seed(1)  # the same CVAE noise in both runs
        out = model(x["qpos"], x["images"], x["effort"], x["actions"], x["is_pad"])
        loss = act_loss(out, x["actions"], x["is_pad"], MODEL.kl_weight)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def test_fused_adamw_makes_the_same_updates_as_the_plain_one() -> None:
    plain, fused = _one_step(fused=False), _one_step(fused=True)
    dim = MODEL.hidden_dim
    for name in plain:
        a, b = plain[name], fused[name]
        if name.endswith("in_proj_bias"):
            # The key projection's bias has a gradient of exactly zero in exact arithmetic
            # (softmax ignores a shift shared by all keys); Adam divides the rounding noise
            # there by its own magnitude, so both optimisers move it by up to lr per step
            # in noise-driven directions. Only its bound is comparable.
            assert (b[dim : 2 * dim] - a[dim : 2 * dim]).abs().max() <= 2 * 3 * 1e-3
            a = torch.cat([a[:dim], a[2 * dim :]])
            b = torch.cat([b[:dim], b[2 * dim :]])
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5, msg=name)


class ReferenceEnsembler:
    """ACT's temporal ensembling written out plainly: a list of chunks, oldest first."""

    def __init__(self, k: int, decay: float) -> None:
        self.k, self.decay, self.t, self.chunks = k, decay, 0, deque(maxlen=k)

    def add(self, chunk: np.ndarray) -> None:
        self.chunks.append((self.t, chunk))

    def step(self) -> np.ndarray:
        rows = [c[self.t - t0] for t0, c in self.chunks if 0 <= self.t - t0 < self.k]
        w = np.exp(-self.decay * np.arange(len(rows)))
        self.t += 1
        return (w / w.sum()) @ np.stack(rows)


@pytest.mark.parametrize("decay", [0.0, 0.01, 0.5])
def test_ring_buffer_ensembler_equals_the_plain_formula(decay: float) -> None:
    rng = np.random.default_rng(3)
    k = 7
    ring, plain = TemporalEnsembler(k, decay), ReferenceEnsembler(k, decay)
    for t in range(40):
        chunk = rng.normal(size=(k, 3))
        if t % 3 != 2:  # some steps without a query: older chunks must still cover them
            ring.add_chunk(chunk)
            plain.add(chunk)
        elif t == 2:
            ring.add_chunk(chunk)  # the first steps need a chunk
            plain.add(chunk)
        np.testing.assert_allclose(ring.step(), plain.step(), rtol=1e-12, atol=1e-12)
    ring.reset()
    with pytest.raises(RuntimeError):
        ring.step()


def _policy(precision: str) -> tuple[ACTPolicy, ACTModel]:
    torch.manual_seed(0)
    model = ACTModel(MODEL)
    rng = np.random.default_rng(0)
    stats = NormStats.from_arrays(
        {
            "qpos": [rng.normal(size=(10, MODEL.state_dim))],
            "effort": [rng.normal(size=(10, MODEL.effort_dim))],
            "action": [rng.normal(size=(10, MODEL.action_dim))],
        }
    )
    return ACTPolicy(model, stats, precision=precision), model


def test_policy_query_equals_the_plain_forward_pass() -> None:
    policy, model = _policy("fp32")
    rng = np.random.default_rng(1)
    qpos, effort = rng.normal(size=8), rng.normal(size=7)
    frame = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    chunk = policy.predict_chunk(qpos, {"top": frame}, effort)
    with torch.no_grad():
        out = model(
            torch.tensor(policy.stats.normalize("qpos", qpos), dtype=torch.float32)[None],
            torch.from_numpy(frame).permute(2, 0, 1).float()[None, None] / 255.0,
            torch.tensor(policy.stats.normalize("effort", effort), dtype=torch.float32)[None],
        )
    expected = policy.stats.denormalize("action", out.actions[0].double().numpy())
    np.testing.assert_allclose(chunk, expected, rtol=0, atol=0)


def test_bf16_autocast_matches_float32_to_bf16_precision() -> None:
    paper = preset("paper").model.replace(
        inputs="position+force", camera_names=("top", "wrist"), backbone_norm="group"
    )
    torch.manual_seed(0)
    model = ACTModel(paper).eval()
    x = _batch(paper, hw=(64, 80))
    with torch.no_grad():
        plain = model(x["qpos"], x["images"], x["effort"]).actions
        with autocast("cpu", "bf16"):
            fast = model(x["qpos"], x["images"], x["effort"]).actions
    assert fast.dtype == torch.bfloat16  # autocast really ran the head in bf16
    error = (fast.float() - plain).abs().max() / plain.abs().max()
    assert error < 0.05, f"bf16 deviates by {error:.3f} of the output scale"


def test_bf16_policy_queries_match_the_float32_policy_and_leave_its_weights_alone() -> None:
    plain, model = _policy("fp32")
    fast = ACTPolicy(model, plain.stats, precision="bf16")
    rng = np.random.default_rng(2)
    qpos, effort = rng.normal(size=8), rng.normal(size=7)
    frame = {"top": rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)}
    a, b = plain.predict_chunk(qpos, frame, effort), fast.predict_chunk(qpos, frame, effort)
    scale = np.abs(a).max()
    assert np.abs(a - b).max() / scale < 0.05
    assert next(model.parameters()).dtype == torch.float32  # the copy is bf16, not the model
    for _ in range(3):  # and the ensembled per-tick path runs on it
        assert fast.act(qpos, frame, effort).shape == (8,)


def test_auto_precision_resolves_to_a_concrete_one_and_rejects_unknown() -> None:
    assert resolve_precision("auto", "cpu") in ("fp32", "bf16")
    assert resolve_precision("fp32", "cpu") == "fp32"
    with pytest.raises(ValueError, match="precision"):
        resolve_precision("fp16", "cpu")
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(data_dir="d", out_dir="o", precision="half")


def _config(data: Path, out: Path, **changes) -> TrainConfig:
    base = {
        **preset("small").train_overrides,
        "steps": 60,
        "batch_size": 8,
        "val_every_steps": 30,
        "val_samples": 8,
        "checkpoint_every_steps": 30,
        "log_every_steps": 10,
        "progress_bar": False,
    }
    return TrainConfig(data_dir=str(data), out_dir=str(out), **{**base, **changes})


def test_bf16_training_follows_the_float32_loss_curve(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    plain = train(_config(synthetic_dataset, tmp_path / "fp32"), MODEL)
    fast = train(_config(synthetic_dataset, tmp_path / "bf16", precision="bf16"), MODEL)
    a = np.array([r["loss"] for r in plain.history])
    b = np.array([r["loss"] for r in fast.history])
    assert a[-1] < 0.7 * a[0] and b[-1] < 0.7 * b[0]  # both learn
    assert np.max(np.abs(a - b) / a) < 0.15  # and along the same curve
    saved = ckpt.load(tmp_path / "bf16" / ckpt.LAST_POLICY_NAME)
    assert saved["precision"] == "bf16"


def test_cosine_schedule_shape_and_exact_resume(synthetic_dataset: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(data_dir="d", out_dir="o", steps=100, lr_schedule="cosine", warmup_steps=10)
    factors = [cfg.lr_factor(s) for s in range(100)]
    assert factors[0] == pytest.approx(0.1) and factors[9] == pytest.approx(1.0)
    assert factors[-1] == pytest.approx(cfg.lr_final_fraction)
    assert all(a >= b for a, b in zip(factors[9:], factors[10:], strict=False))
    assert TrainConfig(data_dir="d", out_dir="o").lr_factor(50) == 1.0
    assert not math.isnan(sum(factors))

    kwargs = {"steps": 12, "lr_schedule": "cosine", "warmup_steps": 3, "log_every_steps": 1}
    straight = train(_config(synthetic_dataset, tmp_path / "a", **kwargs), MODEL)

    def interrupt(record: dict) -> None:
        if record["event"] == "step" and record["step"] >= 5:
            raise KeyboardInterrupt

    cfg_b = _config(synthetic_dataset, tmp_path / "b", **kwargs)
    with pytest.raises(KeyboardInterrupt):
        train(cfg_b, MODEL, on_progress=interrupt)
    train(cfg_b, MODEL, resume=True)
    a = ckpt.load(tmp_path / "a" / ckpt.LAST_POLICY_NAME)["model"]
    b = ckpt.load(tmp_path / "b" / ckpt.LAST_POLICY_NAME)["model"]
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
    assert straight.step == 12
