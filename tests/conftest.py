"""Shared pytest configuration: offscreen MuJoCo rendering on machines without a display,
and the Ray test cluster."""

import os

import pytest

# Must be set before the first `import mujoco`: EGL renders offscreen on a CPU-only box.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


@pytest.fixture(scope="session")
def ray_cluster():
    """A real Ray cluster on 127.0.0.1, started once for the tests that need one and
    killed at the end (benchmarks/_ray_cluster.py): a head that runs no stage (it has
    the drivers, their stage boards and Ray's control services) and one worker node with
    the machine's two CPUs, so a test can lose the worker node and the head survives."""
    pytest.importorskip("ray")
    from benchmarks._ray_cluster import local_ray_cluster

    with local_ray_cluster(head_cpus=0, worker_cpus=(2,)) as running:
        yield running


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the tests that use ``ray_cluster`` last, one after another: the session's
    cluster then starts just before them and is killed right after, and its idle
    daemons never share the two cores with the timing-sensitive control-loop tests."""
    uses_ray = [item for item in items if "ray_cluster" in getattr(item, "fixturenames", ())]
    if uses_ray:
        others = [item for item in items if "ray_cluster" not in getattr(item, "fixturenames", ())]
        items[:] = others + uses_ray
