"""Tests for learning/train.py: resume == uninterrupted, determinism, run files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from gelloforce.learning import checkpoint as ckpt
from gelloforce.learning.act.config import preset
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.progress import read_progress
from gelloforce.learning.train import RunExistsError, train
from gelloforce.learning.train_config import TrainConfig

MODEL = preset("small").model.replace(inputs="position+force", dropout=0.1)


def config(data: Path, out: Path, **changes) -> TrainConfig:
    base = {
        **preset("small").train_overrides,
        "steps": 12,
        "batch_size": 4,
        "val_every_steps": 4,
        "val_samples": 8,
        "checkpoint_every_steps": 5,
        "log_every_steps": 2,
        "progress_bar": False,
    }
    return TrainConfig(data_dir=str(data), out_dir=str(out), **{**base, **changes})


def weights(run: Path) -> dict[str, torch.Tensor]:
    return ckpt.load(run / ckpt.LAST_POLICY_NAME)["model"]


def test_resumed_run_matches_uninterrupted_run_bitwise(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    straight = train(config(synthetic_dataset, tmp_path / "a"), MODEL)

    def interrupt_at_7(record: dict) -> None:
        if record.get("step") == 7 or (record["event"] == "step" and record["step"] >= 7):
            raise KeyboardInterrupt

    cfg_b = config(synthetic_dataset, tmp_path / "b", log_every_steps=1)
    with pytest.raises(KeyboardInterrupt):
        train(cfg_b, MODEL, on_progress=interrupt_at_7)
    saved = ckpt.load(tmp_path / "b" / ckpt.CHECKPOINT_NAME)
    assert saved["step"] == 7  # saved at the interruption, not at the last periodic checkpoint
    assert not (tmp_path / "b" / ckpt.LAST_POLICY_NAME).exists()
    resumed = train(cfg_b.replace(log_every_steps=2), MODEL, resume=True)
    assert resumed.step == straight.step == 12
    a, b = weights(tmp_path / "a"), weights(tmp_path / "b")
    assert a.keys() == b.keys()
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
    assert resumed.best_val_loss == straight.best_val_loss
    # The progress file holds each step once, even across the interruption.
    steps = [r["step"] for r in read_progress(tmp_path / "b") if r["event"] == "step"]
    assert steps == sorted(set(steps)) and steps[-1] == 12


def test_same_seed_same_run_other_seed_other_run(synthetic_dataset: Path, tmp_path: Path) -> None:
    first = train(config(synthetic_dataset, tmp_path / "s0", steps=4), MODEL)
    again = train(config(synthetic_dataset, tmp_path / "s0b", steps=4), MODEL)
    other = train(config(synthetic_dataset, tmp_path / "s1", steps=4, seed=1), MODEL)
    assert [r["loss"] for r in first.history] == [r["loss"] for r in again.history]
    assert [r["loss"] for r in first.history] != [r["loss"] for r in other.history]


def test_run_files_progress_and_refusals(synthetic_dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    seen: list[dict] = []
    result = train(config(synthetic_dataset, run, steps=4), MODEL, on_progress=seen.append)
    for name in ("config.json", "normalization.json", "loss_curve.png", "progress.jsonl"):
        assert (run / name).is_file(), name
    assert (run / "loss_curve.png").read_bytes()[:4] == b"\x89PNG"
    records = read_progress(run)
    assert records == json.loads(json.dumps(seen))
    assert [r["event"] for r in records][0] == "start" and records[-1]["event"] == "done"
    last_step = [r for r in records if r["event"] == "step"][-1]
    assert last_step["step"] == 4 and last_step["val_loss"] is not None
    assert last_step["eta_s"] == 0.0 and last_step["loss"] > 0
    # The stage's cost: setup before the loop, and the whole call at the end.
    assert records[0]["setup_s"] > 0
    assert records[-1]["wall_s"] >= records[0]["setup_s"] + last_step["elapsed_s"]
    saved_config = json.loads((run / "config.json").read_text())
    assert saved_config["rate_hz"] == 50.0  # the rate its rollouts will run at
    split = saved_config["split"]
    # Episode 4 of the synthetic set is labelled unsuccessful: it is not trained on.
    assert (len(split["train"]), len(split["val"])) == (3, 1)
    assert not any(p.endswith("episode_4.hdf5") for p in split["train"] + split["val"])
    stats = NormStats.from_dict(json.loads((run / "normalization.json").read_text()))
    saved = NormStats.from_dict(ckpt.load(result.policy_path)["norm_stats"])
    for name in ("qpos", "effort", "action"):
        assert stats.mean[name].tolist() == saved.mean[name].tolist()
    assert saved.mean["effort"].shape == (7,)  # the gripper padding column is not used

    with pytest.raises(RunExistsError):
        train(config(synthetic_dataset, run, steps=4), MODEL)
    with pytest.raises(ValueError, match="lr"):
        train(config(synthetic_dataset, run, steps=6, lr=0.5), MODEL, resume=True)
    with pytest.raises(ValueError, match="inputs"):
        train(
            config(synthetic_dataset, run, steps=6), MODEL.replace(inputs="position"), resume=True
        )
    with pytest.raises(FileNotFoundError):
        train(config(synthetic_dataset, tmp_path / "none"), MODEL, resume=True)
    # The same folders through a link are the same run (an experiment run from a frozen
    # checkout whose runs/ links to the original); another folder is not.
    (tmp_path / "data_link").symlink_to(synthetic_dataset, target_is_directory=True)
    (tmp_path / "run_link").symlink_to(run, target_is_directory=True)
    linked = config(tmp_path / "data_link", tmp_path / "run_link", steps=6)
    assert train(linked, MODEL, resume=True).step == 6
    with pytest.raises(ValueError, match="data_dir"):
        train(config(tmp_path / "cam", run, steps=7), MODEL, resume=True)
    with pytest.raises(ValueError, match="missing cameras"):
        train(config(synthetic_dataset, tmp_path / "cam"), MODEL.replace(camera_names=("wrist",)))


def test_episodes_recorded_at_different_rates_are_refused(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    """A chunk of actions means a duration only at one rate: training on a mix would
    teach motions no rollout rate can replay."""
    from gelloforce.episode.synthetic import write_synthetic_episode

    mixed = tmp_path / "mixed"
    shutil.copytree(synthetic_dataset, mixed)
    write_synthetic_episode(
        mixed, 9, num_steps=40, cameras=("top",), image_hw=(24, 32), rate_hz=25.0
    )
    with pytest.raises(ValueError, match="different rates: 25 Hz .*50 Hz"):
        train(config(mixed, tmp_path / "run"), MODEL)
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_a_damaged_episode_file_stops_training_unless_it_is_skipped_on_purpose(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    """An episode file HDF5 cannot open (a truncated copy) was left out with a log line
    only: the dataset shrank unseen. Now training refuses, naming it; the flag trains on
    the rest and says so."""
    from gelloforce.episode import list_episodes
    from gelloforce.learning.train import InvalidEpisodesError

    damaged = tmp_path / "damaged"
    shutil.copytree(synthetic_dataset, damaged)
    good = list_episodes(damaged)
    victim = good[-1]
    victim.write_bytes(victim.read_bytes()[:4096])  # a copy cut short
    with pytest.raises(InvalidEpisodesError, match=rf"1 episode file\(s\) .* {victim.name}"):
        train(config(damaged, tmp_path / "run"), MODEL)
    assert not (tmp_path / "run").exists()  # refused before anything was written
    result = train(config(damaged, tmp_path / "run", skip_invalid_episodes=True), MODEL)
    split = json.loads((tmp_path / "run" / "config.json").read_text())["split"]
    used = set(split["train"]) | set(split["val"])
    assert result.step == 12
    assert str(victim) not in used and len(used) == len(good) - 1


def test_a_snapshot_is_loaded_by_its_step_as_eval_policy_names_it(
    synthetic_dataset: Path, tmp_path: Path
) -> None:
    """``eval --policy step<N>`` rolls out the snapshot an experiment's selection chose."""
    from gelloforce.learning.policy import ACTPolicy

    run = tmp_path / "run"
    train(config(synthetic_dataset, run, snapshot_every_steps=6), MODEL)
    assert ckpt.snapshot_steps(run) == [6, 12]
    early = ACTPolicy.load(run, which="step6")
    last = ACTPolicy.load(run, which="last")
    first = next(iter(early.model.state_dict()))
    assert not torch.equal(early.model.state_dict()[first], last.model.state_dict()[first])
    with pytest.raises(FileNotFoundError, match=r"kept: \[6, 12\]"):
        ACTPolicy.load(run, which="step7")
