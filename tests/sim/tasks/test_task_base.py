"""Task base classes: seed checks, manual-field validation, unbound-task errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gelloforce.sim.tasks.base import ManualField, TaskNotBoundError, check_seed
from gelloforce.sim.tasks.door_opening import DoorOpening
from gelloforce.sim.tasks.nut_assembly import NutAssembly


@pytest.mark.parametrize("seed", [0, 1, 2**40, np.int64(7)])
def test_valid_seeds_pass(seed) -> None:
    assert check_seed(seed) == int(seed)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, None])
def test_invalid_seeds_are_rejected(seed) -> None:
    with pytest.raises(ValueError, match="non-negative integer"):
        check_seed(seed)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"key": "not an id"}, "identifier"),
        ({"min_value": 2.0, "max_value": 1.0}, "must be below"),
        ({"max_value": float("inf")}, "finite"),
    ],
)
def test_bad_manual_field_is_rejected(kwargs: dict, message: str) -> None:
    base = {"key": "x_cm", "label": "x", "unit": "cm", "min_value": 0.0, "max_value": 1.0}
    with pytest.raises(ValueError, match=message):
        ManualField(**(base | kwargs))


def test_table_height_must_be_known_before_use() -> None:
    with pytest.raises(TaskNotBoundError, match="build"):
        _ = DoorOpening().table_top_z


def test_non_finite_table_height_is_rejected() -> None:
    with pytest.raises(ValueError, match="finite"):
        DoorOpening().build(mujoco.MjSpec(), float("nan"))


def test_tasks_harden_friction_but_keep_a_stiffer_scene_setting() -> None:
    spec = mujoco.MjSpec()
    spec.option.impratio = 50.0
    NutAssembly().build(spec, 0.0)
    assert spec.option.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert spec.option.impratio == 50.0
    spec = mujoco.MjSpec()
    NutAssembly().build(spec, 0.0)
    assert spec.option.impratio == 10.0
