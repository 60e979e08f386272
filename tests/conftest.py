"""Shared pytest configuration: offscreen MuJoCo rendering on machines without a display,
and the Ray test cluster."""

import os

import pytest

# Must be set before the first `import mujoco`: EGL renders offscreen on a CPU-only box.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# The training stack's LLVM (torchvision -> torch._dynamo -> triton) before Mesa's, which
# MuJoCo's EGL context loads: in the other order the two collide and the process
# segfaults (learning/stages.py, where the recording stage does the same). A test process
# may run a recording test and then a training one, e.g. tests/app/commands/
# test_record_commands.py then test_learn_command.py in one process did.
import gelloforce.learning.train  # noqa: F401

#: The session's Ray cluster while it runs (stopped early: see pytest_runtest_teardown).
_RAY: dict[str, object] = {}


@pytest.fixture(scope="session")
def ray_cluster():
    """A real Ray cluster on 127.0.0.1, started once for the tests that need one and
    killed right after the last of them (benchmarks/_ray_cluster.py): a head that runs no
    stage (it has the drivers, their stage boards and Ray's control services) and one
    worker node with the machine's two CPUs, so a test can lose the worker node and the
    head survives."""
    pytest.importorskip("ray")
    from benchmarks._ray_cluster import local_ray_cluster

    with local_ray_cluster(head_cpus=0, worker_cpus=(2,)) as running:
        _RAY["cluster"] = running
        yield running
        _RAY.pop("cluster", None)


def _uses(item: pytest.Item, fixture: str) -> bool:
    return fixture in getattr(item, "fixturenames", ())


#: Test modules that start franka-sim, which always listens on libfranka's fixed port
#: (tests/control/follower/franka_sim_server.py holds a lock while one runs): one worker
#: runs them all, instead of one worker waiting on the other's lock.
_FRANKA_SIM_MODULES = (
    "test_fr3_franka_sim.py",
    "test_fr3_control_process.py",
    "test_browser_recover.py",
)


#: Test modules that `pip install` this checkout into a temporary tree (the layer contract
#: and the type checker on what a user installs): setuptools builds in the checkout's own
#: ``build/``, so two at once on two workers race on it. One worker runs them.
_INSTALLING_MODULES = ("test_layers.py", "test_types.py")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the tests that use ``ray_cluster`` first, one after another, on one worker
    when the suite runs on several (``-n 2 --dist loadgroup``): the longest group starts
    first, so the other worker's tests overlap it rather than wait for it at the end.
    The cluster is killed as soon as the last of them ends (pytest_runtest_teardown), so
    its idle daemons do not share the cores with the rest of that worker's tests. The
    franka-sim modules form a group of their own for the same reason as its lock, and so
    do the modules that install the checkout."""
    for item in items:
        if _uses(item, "ray_cluster"):
            item.add_marker(pytest.mark.xdist_group("ray"))
        elif item.path.name in _FRANKA_SIM_MODULES:
            item.add_marker(pytest.mark.xdist_group("franka_sim"))
        elif item.path.name in _INSTALLING_MODULES:
            item.add_marker(pytest.mark.xdist_group("installs_the_checkout"))
    uses_ray = [item for item in items if _uses(item, "ray_cluster")]
    items[:] = uses_ray + [item for item in items if not _uses(item, "ray_cluster")]


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> None:
    """Stop the Ray cluster once no Ray test follows (its fixture's own teardown, at the
    session's end, then finds nothing left to stop)."""
    cluster = _RAY.get("cluster")
    last_ray_test = _uses(item, "ray_cluster") and (
        nextitem is None or not _uses(nextitem, "ray_cluster")
    )
    if cluster is not None and last_ray_test:
        cluster.stop()  # type: ignore[attr-defined]
        _RAY.pop("cluster", None)
