"""One simulated rig per task for the expert tests (building one takes ~0.5 s)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def rigs():
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    built: dict[str, object] = {}

    def get(task: str):
        if task not in built:
            built[task] = build_sim_rig(SimRigConfig(task=task, seed=0))
        return built[task]

    yield get
    for rig in built.values():
        rig.close()
