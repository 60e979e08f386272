"""The failure-mode summary beside Table I (learning/failure_modes.py)."""

from __future__ import annotations

from gelloforce.learning.failure_modes import (
    UNDESCRIBED,
    failure_kind,
    failure_modes_markdown,
    tabulate,
)


def _rollout(success: bool, failure: str | None = None, fault: str | None = None) -> dict:
    return {"seed": 3000, "success": success, "failure": failure, "fault": fault}


def test_descriptions_group_by_their_words_not_their_numbers() -> None:
    assert failure_kind("the drawer opened 4.2 cm of the 15 needed") == (
        "the drawer opened # cm of the # needed"
    )
    assert failure_kind("tilted -3 deg") == "tilted # deg"
    assert failure_kind(None) == failure_kind("") == UNDESCRIBED


def test_failures_are_counted_per_kind_with_an_example_and_faults_named() -> None:
    rollouts = [
        _rollout(True),
        _rollout(False, "the handle was hardly turned (0 % of the release): still latched"),
        _rollout(False, "the handle was hardly turned (3 % of the release): still latched"),
        _rollout(False, "unlatched, but the door swung only 28 % of the angle needed"),
        _rollout(False, None, "external torque 76.8 Nm on joint 4 exceeds 60 Nm (collision)"),
        _rollout(False),
    ]
    failed, kinds = tabulate(rollouts)
    assert failed == 5
    assert [(k["kind"], k["count"]) for k in kinds] == [
        ("the handle was hardly turned (# % of the release): still latched", 2),
        (UNDESCRIBED, 1),
        ("fault: external torque # Nm on joint # exceeds # Nm (collision)", 1),
        ("unlatched, but the door swung only # % of the angle needed", 1),
    ]
    assert kinds[0]["example"].startswith("the handle was hardly turned (0 %")


def test_the_markdown_has_a_row_per_kind_and_says_when_nothing_failed() -> None:
    text = failure_modes_markdown(
        {
            "drawer_opening": {"position": [_rollout(True)] * 3},
            "door_opening": {"position": [_rollout(False, "a | b 1 cm")], "diagnostic": []},
        }
    )
    assert "| position | 0 of 3 | — | — | — |" in text
    assert "| position | 1 of 1 | a / b # cm | 1 | a / b 1 cm |" in text  # no broken row
    assert "| diagnostic | 0 of 0 |" in text
