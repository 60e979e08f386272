"""The training speed-ups change no result: the one-gather shift equals pad-then-crop
bit for bit (on float images and on the stored uint8 frames), the data path shifts
exactly what the training step shifted before, and leaving uninitialised memory unfilled
in deterministic mode trains the same weights."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gelloforce.episode import list_episodes
from gelloforce.learning.act.config import preset
from gelloforce.learning.augment import random_shift, random_shift_frames, random_shift_padded
from gelloforce.learning.dataset import ChunkDataset, compute_stats
from gelloforce.learning.seeding import deterministic
from gelloforce.learning.train import _train_step
from gelloforce.learning.train_config import TrainConfig
from gelloforce.learning.train_state import TrainState


@pytest.mark.parametrize(("pad", "hw"), [(1, (5, 7)), (3, (12, 16)), (4, (48, 64)), (9, (8, 8))])
def test_one_gather_shift_equals_pad_then_crop(pad: int, hw: tuple[int, int]) -> None:
    images = torch.rand(5, 2, 3, *hw)
    torch.manual_seed(7)
    fast = random_shift(images, pad)
    after = torch.rand(1)  # the same number of draws: the stream continues alike
    torch.manual_seed(7)
    reference = random_shift_padded(images, pad)
    assert torch.equal(fast, reference)
    assert torch.equal(after, torch.rand(1))
    assert not torch.equal(fast, images)


def test_shifting_the_uint8_frames_equals_shifting_the_float_images() -> None:
    frames = torch.randint(0, 256, (6, 2, 24, 32, 3), dtype=torch.uint8)
    torch.manual_seed(3)
    early = random_shift_frames(frames, 4).permute(0, 1, 4, 2, 3).float().div(255.0)
    torch.manual_seed(3)
    late = random_shift_padded(frames.permute(0, 1, 4, 2, 3).float().div(255.0), 4)
    assert torch.equal(early, late)
    assert random_shift_frames(frames, 0) is frames


def test_batches_shift_what_the_training_step_shifted_before(synthetic_dataset: Path) -> None:
    config = preset("cpu").model.replace(camera_names=("top",), chunk_size=10)
    episodes = list_episodes(synthetic_dataset)
    data = ChunkDataset(episodes, config, compute_stats(episodes, config))
    indices = torch.tensor([0, 3, 17, 44, len(data) - 1])
    torch.manual_seed(11)
    shifted = data.batch(indices, torch.device("cpu"), shift_px=4)
    torch.manual_seed(11)
    plain = data.batch(indices, torch.device("cpu"))
    assert torch.equal(shifted["images"], random_shift_padded(plain["images"], 4))
    for key in ("qpos", "effort", "actions", "is_pad"):
        assert torch.equal(shifted[key], plain[key]), key
    data.close()


def _steps(data: ChunkDataset, cfg: TrainConfig, fill: bool) -> dict[str, torch.Tensor]:
    config = data.config
    with deterministic(0, torch.device("cpu")):
        torch.utils.deterministic.fill_uninitialized_memory = fill  # type: ignore[attr-defined]
        state = TrainState.new(config, cfg, torch.device("cpu"))
        base = [group["lr"] for group in state.optimizer.param_groups]
        for _ in range(3):
            _train_step(state, data, cfg, base, "fp32", torch.device("cpu"))
    return {k: v.detach().clone() for k, v in state.model.state_dict().items()}


def test_unfilled_uninitialised_memory_trains_the_same_weights(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    cpu = preset("cpu")
    config = cpu.model.replace(camera_names=("top",), chunk_size=10, backbone_norm="group")
    episodes = list_episodes(synthetic_dataset)
    data = ChunkDataset(episodes, config, compute_stats(episodes, config))
    cfg = TrainConfig(
        data_dir=str(synthetic_dataset),
        out_dir=str(tmp_path),
        **{**cpu.train_overrides, "batch_size": 4, "steps": 10, "warmup_steps": 2},
    )
    filled, unfilled = _steps(data, cfg, True), _steps(data, cfg, False)
    for name, value in filled.items():
        assert torch.equal(value, unfilled[name]), name
    data.close()


def test_deterministic_restores_the_fill_setting() -> None:
    before = torch.utils.deterministic.fill_uninitialized_memory  # type: ignore[attr-defined]
    with deterministic(0, torch.device("cpu")):
        assert not torch.utils.deterministic.fill_uninitialized_memory  # type: ignore[attr-defined]
    assert torch.utils.deterministic.fill_uninitialized_memory == before  # type: ignore[attr-defined]


@pytest.mark.parametrize(("every_s", "plots"), [(float("inf"), [4, 12]), (0.0, [4, 8, 12])])
def test_the_loss_curve_is_drawn_at_most_once_a_period_and_at_the_end(
    synthetic_dataset: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    every_s: float,
    plots: list[int],
) -> None:
    import gelloforce.learning.train as train_module

    drawn: list[int] = []
    real = train_module.plot_loss_curve

    def counting(history, path):
        drawn.append(history[-1]["step"])
        return real(history, path)

    monkeypatch.setattr(train_module, "PLOT_EVERY_S", every_s)
    monkeypatch.setattr(train_module, "plot_loss_curve", counting)
    config = preset("small").model.replace(camera_names=("top",), chunk_size=10)
    cfg = TrainConfig(
        data_dir=str(synthetic_dataset),
        out_dir=str(tmp_path / "run"),
        steps=12,
        batch_size=4,
        checkpoint_every_steps=4,
        log_every_steps=4,
        val_every_steps=6,
        val_samples=4,
        progress_bar=False,
    )
    train_module.train(cfg, config)
    assert drawn == plots  # the first checkpoint draws, then the period, the end always
    assert (tmp_path / "run" / "loss_curve.png").is_file()


def test_image_positions_are_computed_once_per_shape() -> None:
    from gelloforce.learning.act.model import ACTModel
    from gelloforce.learning.act.positional import sine_2d

    config = preset("small").model.replace(camera_names=("a", "b"), backbone_norm="group")
    model = ACTModel(config).eval()
    images = torch.rand(2, 2, 3, 24, 32)
    with torch.no_grad():
        _, pos = model._image_tokens(images)
        _, again = model._image_tokens(images[:1])
    height, width = 3, 4  # 24x32 after two ResNet stages
    grid = sine_2d(height, width, config.hidden_dim).repeat(1, 1, 2)
    expected = grid.flatten(1).transpose(0, 1)
    assert pos.shape == (2, 2 * height * width, config.hidden_dim)
    assert torch.equal(pos[1], expected) and torch.equal(again[0], expected)
    assert len(model._positions) == 1
