"""Task names that light modules need without loading MuJoCo (the web app's forms, the
experiment's defaults); ``sim.tasks.TASKS`` is the registry they are checked against
(tests/sim/tasks/test_task_registry.py)."""

from __future__ import annotations

#: Table I's columns in the paper's order, every simulated task of the registry: what an
#: experiment runs unless told otherwise (the CLI, the web job form, ``--paper-protocol``).
TABLE_I_TASKS: tuple[str, ...] = (
    "nut_assembly",
    "door_opening",
    "drawer_opening",
    "whiteboard_erasing",
)
