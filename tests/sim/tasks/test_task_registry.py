"""The task registry: every task by name, a clear error for a wrong one."""

from __future__ import annotations

import pytest

from gelloforce.sim.tasks import (
    TASKS,
    RealTask,
    SimTask,
    UnknownTaskError,
    make_task,
    simulated_task_names,
)


def test_registry_holds_the_four_tasks() -> None:
    assert set(TASKS) == {"nut_assembly", "door_opening", "drawer_opening", "whiteboard_erasing"}


@pytest.mark.parametrize("name", sorted(TASKS))
def test_make_task_returns_a_fresh_instance_with_that_name(name: str) -> None:
    task = make_task(name)
    assert task.name == name
    assert make_task(name) is not task
    assert isinstance(task, SimTask if task.simulated else RealTask)


def test_table_i_tasks_are_the_simulated_ones_in_the_registrys_order() -> None:
    """The light list the CLI and the web form default to is the registry's."""
    from gelloforce.sim.task_names import TABLE_I_TASKS

    assert tuple(n for n in TASKS if n in simulated_task_names()) == TABLE_I_TASKS
    assert sorted(TABLE_I_TASKS) == simulated_task_names()


def test_unknown_name_lists_valid_ones() -> None:
    with pytest.raises(UnknownTaskError) as err:
        make_task("peg_in_hole")
    message = str(err.value)
    assert "peg_in_hole" in message
    for name in TASKS:
        assert name in message


def test_simulated_task_names() -> None:
    assert simulated_task_names() == [
        "door_opening",
        "drawer_opening",
        "nut_assembly",
        "whiteboard_erasing",
    ]
