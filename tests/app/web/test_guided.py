"""confirm_controller (app/web/guided.py): a condition's leader compensation is set and read back.

A stand-in for the control process answers the supervisor's calls the way ``ControlClient``
does; the real process is exercised in tests/control/test_control_process.py.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import pytest

from gelloforce.app.web.guided import ControllerNotConfirmed, confirm_controller
from tests.control.message_samples import status


class _Rig:
    """Records the calls; ``ignore_compensation`` plays a rig that does not switch it."""

    def __init__(self, ignore_compensation: bool = False) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.state = status(controller="none", k_f=0.0, compensation=False)
        self.ignore_compensation = ignore_compensation

    def call(self, method: str, *args: Any) -> Any:
        self.calls.append((method, args))
        if method == "set_controller":
            self.state = replace(self.state, controller=args[0])
        elif method == "set_kf":
            self.state = replace(self.state, k_f=float(args[0]))
        elif method == "set_compensation" and not self.ignore_compensation:
            self.state = replace(self.state, compensation=bool(args[0]))
        elif method == "status":
            return self.state
        return {}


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
    assert ("set_compensation", (compensation,)) in rig.calls
    assert rig.calls[-1][0] == "status"  # read back after every setting
    assert rig.state.compensation is compensation


def test_a_rig_that_keeps_the_other_compensation_stops_the_step() -> None:
    rig = _Rig(ignore_compensation=True)
    with pytest.raises(
        ControllerNotConfirmed, match="did not confirm the settings of Controller B"
    ):
        confirm_controller(_state(rig), "fp", 0.02, "Controller B", compensation=True)
