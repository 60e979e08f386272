"""A table and nothing else: the smallest scene a task can be built, tested and scripted in."""

from __future__ import annotations

import mujoco

from gelloforce.sim.tasks.base import SimTask

TABLE_HALF_SIZE_M = (0.6, 0.6, 0.02)
"""Table top 1.2 m x 1.2 m centred 0.5 m in front of the robot base (world origin)."""


def bare_table_spec(table_top_z: float = 0.0, timestep_s: float = 0.001) -> mujoco.MjSpec:
    """A spec with a fixed table whose top is the plane z = ``table_top_z``.

    Same physics options as the Panda scene (1 kHz, implicitfast), so task dynamics tuned
    here carry over.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "bare_table"
    spec.compiler.degree = False  # angles in radians, like the rest of the project
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    hx, hy, hz = TABLE_HALF_SIZE_M
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[0.5, 0.0, table_top_z - hz],
        rgba=[0.6, 0.5, 0.4, 1.0],
    )
    spec.worldbody.add_light(pos=[0.5, 0.0, table_top_z + 1.5], dir=[0.0, 0.0, -1.0])
    return spec


def compile_task_scene(
    task: SimTask, table_top_z: float = 0.0, seed: int = 0
) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Build ``task`` on a bare table, compile, bind and reset it to ``seed``."""
    spec = bare_table_spec(table_top_z)
    task.build(spec, table_top_z)
    model = spec.compile()
    data = mujoco.MjData(model)
    task.bind(model, data)
    task.reset(model, data, seed)
    return model, data
