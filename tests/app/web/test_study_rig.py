"""confirm_controller (app/web/study_rig.py): a condition's leader compensation is set and read back.

A stand-in for the control process answers the supervisor's calls the way ``ControlClient``
does; the real process is exercised in tests/control/test_control_process.py.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import pytest

from gelloforce.app.web.study_rig import ControllerNotConfirmed, confirm_controller
from gelloforce.control import messages as msg
from tests.control.message_samples import status


class _Rig:
    """Records the calls; ``ignore_compensation`` plays a rig that does not switch it."""

    def __init__(self, ignore_compensation: bool = False) -> None:
        self.calls: list[msg.Command[Any]] = []
        self.state = status(controller="none", k_f=0.0, compensation=False)
        self.ignore_compensation = ignore_compensation

    def call(self, command: msg.Command[Any]) -> Any:
        self.calls.append(command)
        if isinstance(command, msg.SetController):
            self.state = replace(self.state, controller=command.name)
            return msg.ControllerReply(controller=command.name)
        if isinstance(command, msg.SetKf):
            self.state = replace(self.state, k_f=command.k_f)
            return msg.GainReply(k_f=command.k_f)
        if isinstance(command, msg.SetCompensation):
            if not self.ignore_compensation:
                self.state = replace(self.state, compensation=command.on)
            return msg.CompensationReply(compensation=self.state.compensation)
        if isinstance(command, msg.Status):
            return self.state
        raise AssertionError(f"confirm_controller sent {command!r}")


def _state(rig: _Rig) -> Any:
    return SimpleNamespace(rig=rig, settings=SimpleNamespace(start_control=True))


@pytest.mark.parametrize("compensation", [True, False])
def test_the_condition_s_compensation_is_set_and_confirmed(compensation: bool) -> None:
    rig = _Rig()
    rig.state = replace(rig.state, compensation=not compensation)  # the rig starts the other way
    assert confirm_controller(_state(rig), "fp", 0.02, "Controller B", compensation) == (
        "fp",
        0.02,
    )
    assert msg.SetCompensation(on=compensation) in rig.calls
    assert rig.calls[-1] == msg.Status()  # read back after every setting
    assert rig.state.compensation is compensation


def test_a_rig_that_keeps_the_other_compensation_stops_the_step() -> None:
    rig = _Rig(ignore_compensation=True)
    with pytest.raises(
        ControllerNotConfirmed, match="did not confirm the settings of Controller B"
    ):
        confirm_controller(_state(rig), "fp", 0.02, "Controller B", compensation=True)
