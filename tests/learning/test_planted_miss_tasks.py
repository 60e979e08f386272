"""Planted misses only where a task's question needs them (``ExperimentConfig.miss_tasks``).

A miss the cameras cannot tell from a good grasp is label noise to a position-only
policy (docs/learning.md, "Planted misses"): the experiment records it in the tasks named,
none in the others, records what each task got in the folder, and refuses to resume a
folder whose demonstrations were recorded with other misses.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from gelloforce.learning.experiment import ExperimentConfig, run_experiment, saved_miss_fractions
from gelloforce.learning.stages import record_stage

SMALL = dict(episodes=2, rollouts=1, seeds=1, cameras={"wrist": (24, 32)})


def test_each_task_gets_the_fraction_of_its_kind() -> None:
    everywhere = ExperimentConfig(miss_fraction=0.2)
    assert {everywhere.miss_fraction_for(t) for t in everywhere.tasks} == {0.2}
    drawer = ExperimentConfig(miss_fraction=0.2, miss_tasks=("drawer_opening",))
    assert drawer.miss_fraction_for("drawer_opening") == 0.2
    assert drawer.miss_fraction_for("door_opening") == 0.0  # none, not the expert's own
    assert (
        ExperimentConfig(miss_tasks=("drawer_opening",)).miss_fraction_for("drawer_opening") is None
    )
    # Read back from JSON the names are a list; any Table I task, not only this call's.
    assert ExperimentConfig(tasks=("nut_assembly",), miss_tasks=["drawer_opening"]).miss_tasks == (
        "drawer_opening",
    )
    with pytest.raises(ValueError, match=r"miss_tasks \['drawr'\] are not tasks"):
        ExperimentConfig(miss_tasks=("drawr",))


def test_a_folder_recorded_with_other_misses_is_not_resumed(tmp_path: Path) -> None:
    """v6's folder (0.2 everywhere, saved before misses were per task) cannot go on with
    the door's misses off: its door demonstrations have them. The drawer's alone can."""
    v6 = ExperimentConfig(tasks=("door_opening", "drawer_opening"), miss_fraction=0.2, **SMALL)
    saved = {k: v for k, v in asdict(v6).items() if k != "miss_tasks"}
    (tmp_path / "experiment_config.json").write_text(json.dumps(saved))
    assert saved_miss_fractions(saved) == {"door_opening": 0.2, "drawer_opening": 0.2}
    changed = ExperimentConfig(
        tasks=("door_opening",), miss_fraction=0.2, miss_tasks=("drawer_opening",), **SMALL
    )
    with pytest.raises(ValueError, match="door_opening's planted misses 0.2 vs 0"):
        run_experiment(changed, tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["experiment_config.json"]
    # "The expert's own" (None) is what it plants: none without the operator-like variation.
    own = ExperimentConfig(tasks=("door_opening",), **SMALL)
    (tmp_path / "experiment_config.json").write_text(json.dumps(asdict(own)))
    with pytest.raises(ValueError, match="door_opening's planted misses 0 vs 0.2"):
        run_experiment(
            ExperimentConfig(tasks=("door_opening",), miss_fraction=0.2, **SMALL),
            tmp_path,
            progress=False,
        )


def test_the_record_stage_plants_misses_only_in_the_named_tasks(tmp_path: Path) -> None:
    """Recorded for real: every demonstration of a task outside ``miss_tasks`` has none,
    however high the fraction, and says so in its metadata; the task named gets them."""
    from gelloforce.episode import list_episodes
    from gelloforce.episode.reader import load_metadata

    config = ExperimentConfig(
        tasks=("nut_assembly",), miss_fraction=1.0, miss_tasks=("drawer_opening",), **SMALL
    )
    record_stage("nut_assembly", config, tmp_path)
    episodes = list_episodes(tmp_path / "data" / "nut_assembly")
    assert len(episodes) == 2
    for path in episodes:
        meta = load_metadata(path)
        assert meta["miss_fraction"] == 0.0 and meta["expert"]["planted_miss"] is False
    planted = ExperimentConfig(tasks=("nut_assembly",), miss_fraction=1.0, **SMALL)
    record_stage("nut_assembly", planted, tmp_path / "planted")
    for path in list_episodes(tmp_path / "planted" / "data" / "nut_assembly"):
        assert load_metadata(path)["expert"]["planted_miss"] is True
