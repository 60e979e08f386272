"""Manipulation tasks by name: simulated ones in MuJoCo, real ones scored by the experimenter."""

from __future__ import annotations

from collections.abc import Callable

from gelloforce.sim.tasks.base import ManualField, RealTask, SimTask, Task, TaskNotBoundError
from gelloforce.sim.tasks.door_opening import DoorGeometry, DoorOpening, DoorOpeningConfig
from gelloforce.sim.tasks.drawer_opening import ChestGeometry, DrawerOpening, DrawerOpeningConfig
from gelloforce.sim.tasks.nut_assembly import NutAssembly, NutAssemblyConfig, NutGeometry
from gelloforce.sim.tasks.real_tasks import RealDrawerOpening, RealWhiteboardErasing
from gelloforce.sim.tasks.whiteboard_erasing import (
    BoardGeometry,
    EraserGeometry,
    WhiteboardErasing,
    WhiteboardErasingConfig,
)

TASKS: dict[str, Callable[[], Task]] = {
    NutAssembly.name: NutAssembly,
    DoorOpening.name: DoorOpening,
    DrawerOpening.name: DrawerOpening,
    WhiteboardErasing.name: WhiteboardErasing,
}
"""Task factories by name; each call makes a fresh instance with default settings.

``drawer_opening`` and ``whiteboard_erasing`` are the simulated tasks; the robot's
hand-scored ones, :class:`RealDrawerOpening` and :class:`RealWhiteboardErasing`, have the
same names and are not listed (one name, one entry)."""


class UnknownTaskError(KeyError):
    """Raised by ``make_task`` for a name not in ``TASKS``; the message lists the names."""

    def __str__(self) -> str:  # KeyError would otherwise print the message quoted
        return str(self.args[0])


def make_task(name: str) -> Task:
    """A new task instance by registry name, e.g. ``make_task("door_opening")``."""
    try:
        factory = TASKS[name]
    except (KeyError, TypeError):
        valid = ", ".join(sorted(TASKS))
        raise UnknownTaskError(f"unknown task {name!r}; valid tasks: {valid}") from None
    return factory()


def simulated_task_names() -> list[str]:
    """Names of the tasks that run in MuJoCo (for CLI choices and the experiment runner)."""
    return sorted(n for n, f in TASKS.items() if getattr(f, "simulated", False))


__all__ = [
    "TASKS",
    "BoardGeometry",
    "DoorGeometry",
    "DoorOpening",
    "DoorOpeningConfig",
    "ChestGeometry",
    "DrawerOpening",
    "DrawerOpeningConfig",
    "EraserGeometry",
    "ManualField",
    "NutAssembly",
    "NutAssemblyConfig",
    "NutGeometry",
    "RealDrawerOpening",
    "RealWhiteboardErasing",
    "RealTask",
    "SimTask",
    "Task",
    "TaskNotBoundError",
    "UnknownTaskError",
    "make_task",
    "simulated_task_names",
    "WhiteboardErasing",
    "WhiteboardErasingConfig",
]
