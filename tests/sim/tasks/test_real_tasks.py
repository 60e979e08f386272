"""Real tasks: the experimenter's entries are validated and turned into a success label."""

from __future__ import annotations

import pytest

from gelloforce.sim.tasks.real_tasks import RealDrawerOpening as DrawerOpening
from gelloforce.sim.tasks.real_tasks import RealWhiteboardErasing as WhiteboardErasing


@pytest.mark.parametrize(
    "opening_cm, success", [(0.0, False), (14.9, False), (15.0, True), (15.1, True), (40, True)]
)
def test_drawer_success_from_opening(opening_cm: float, success: bool) -> None:
    assert DrawerOpening().score({"opening_cm": opening_cm}) is success


@pytest.mark.parametrize(
    "fraction, success", [(0.0, False), (0.5, False), (0.51, True), (1.0, True)]
)
def test_whiteboard_success_when_most_is_erased(fraction: float, success: bool) -> None:
    assert WhiteboardErasing().score({"fraction_erased": fraction}) is success


def test_numbers_typed_as_text_are_accepted() -> None:
    """The console posts form fields as strings."""
    assert DrawerOpening().score({"opening_cm": "17.5"})


@pytest.mark.parametrize(
    "manual, message",
    [
        ({}, "missing manual field"),
        ({"opening_cm": 20, "fraction_erased": 1.0}, "unknown manual field"),
        ({"opening_cm": "far"}, "expected a number in cm"),
        ({"opening_cm": None}, "expected a number"),
        ({"opening_cm": True}, "expected a number"),
        ({"opening_cm": -1.0}, "outside 0.0..100.0 cm"),
        ({"opening_cm": float("nan")}, "outside"),
    ],
)
def test_bad_drawer_entries_are_rejected(manual: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DrawerOpening().score(manual)


def test_fraction_above_one_is_rejected() -> None:
    with pytest.raises(ValueError, match="fraction_erased"):
        WhiteboardErasing().score({"fraction_erased": 1.5})


@pytest.mark.parametrize("task", [DrawerOpening(), WhiteboardErasing()])
def test_real_tasks_describe_themselves(task) -> None:
    assert task.simulated is False
    assert task.success_criterion and task.description
    assert task.manual_fields
    values = {f.key: f.max_value for f in task.manual_fields}
    assert task.parse_manual(values) == {k: float(v) for k, v in values.items()}
