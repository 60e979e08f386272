"""The bare table scene: table top where asked, physics options of the Panda scene."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gelloforce.sim.tasks.bare_scene import bare_table_spec


@pytest.mark.parametrize("table_top_z", [0.0, 0.75])
def test_table_top_is_at_requested_height(table_top_z: float) -> None:
    model = bare_table_spec(table_top_z).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table = model.geom("table").id
    top = data.geom_xpos[table][2] + model.geom_size[table][2]
    assert top == pytest.approx(table_top_z)
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_a_box_dropped_on_it_comes_to_rest_on_top() -> None:
    spec = bare_table_spec(0.5)
    box = spec.worldbody.add_body(pos=[0.5, 0.0, 0.6])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.02])
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert data.qpos[2] == pytest.approx(0.52, abs=1e-3)
    assert np.abs(data.qvel).max() < 1e-3
