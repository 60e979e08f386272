"""The scene camera shows each task's objects at the policy's input size (24x32)."""

from __future__ import annotations

import mujoco
import pytest

from gelloforce.sim.camera_coverage import pixel_counts
from gelloforce.sim.rig import SimRigConfig, build_sim_rig

#: (task, objects, least pixels each must cover at 24x32 in every scene tried)
CASES = [
    ("nut_assembly", {"nut": ("nut",), "peg": ("peg",)}, {"nut": 12, "peg": 4}),
    ("door_opening", {"lever": ("lever",), "panel": ("panel",)}, {"lever": 2, "panel": 40}),
    (
        "drawer_opening",
        {"handle": ("drawer_opening/handle", "drawer_opening/post"), "front": ("front",)},
        {"handle": 6, "front": 10},
    ),
    (
        "whiteboard_erasing",
        {"ink": ("whiteboard_erasing/ink",), "board": ("whiteboard_erasing/surface",)},
        {"ink": 5, "board": 100},
    ),
]


@pytest.mark.parametrize(("task", "objects", "least"), CASES, ids=[c[0] for c in CASES])
def test_scene_camera_sees_the_task_objects_at_model_resolution(task, objects, least):
    rig = build_sim_rig(SimRigConfig(task=task, seed=0))
    model, data = rig.follower.model, rig.follower.data
    try:
        for seed in (0, 3, 8, 12, 1000, 1007):
            rig.reset(seed)
            mujoco.mj_forward(model, data)
            counts = pixel_counts(model, data, "scene", 24, 32, objects)
            for name, minimum in least.items():
                assert counts[name] >= minimum, (seed, counts)
    finally:
        rig.close()


def test_segmentation_counts_only_the_named_object():
    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    model, data = rig.follower.model, rig.follower.data
    try:
        mujoco.mj_forward(model, data)
        counts = pixel_counts(model, data, "scene", 48, 64, {"nut": ("nut",), "none": ("zzz",)})
        assert counts["none"] == 0
        assert counts["nut"] > 0
    finally:
        rig.close()


def test_wrist_camera_sees_the_mark_from_the_home_pose():
    """The wrist camera looks past the eraser at the board's middle from home: the mark
    is in view before the arm moves (then, over the mark, the eraser hides it)."""
    rig = build_sim_rig(SimRigConfig(task="whiteboard_erasing", seed=0))
    model, data = rig.follower.model, rig.follower.data
    try:
        for seed in (0, 3, 8, 12, 1000, 1007):
            rig.reset(seed)
            counts = pixel_counts(
                model, data, "wrist", 48, 64, {"ink": ("whiteboard_erasing/ink",)}
            )
            assert counts["ink"] >= 8, (seed, counts)
    finally:
        rig.close()
