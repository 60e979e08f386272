"""Follower faults as states of the control process: a robot reflex or a robot that
stopped answering becomes the loop's fault within a tick, and ``recover`` clears it.

Followers that can fault (the FR3's :class:`~control.follower.pylibfranka_follower.PylibfrankaFollower`)
expose ``fault`` (a sentence naming the robot's address and the reason, or None) and
``recover()``; while faulted they keep answering ``state`` with the last reading and
ignore ``command``, so the loop never raises. :class:`FollowerFaultWatch` polls
``fault`` and hands it to the loop through ``TeleopLoop.submit`` (applied at the next
tick boundary, like every command): disengaged, the loop's fault set, and, since a
disengaged loop writes zero goal current, the leader let go in that same tick.

This sits outside ``control/loop.py`` and ``control/process.py`` for now; the lasting
home of ``_apply`` is the loop's tick and of ``_cmd_recover`` the control process.
"""

from __future__ import annotations

import threading
from typing import Any

from gelloforce.control.process import ControlProcess

#: How a follower fault reads in the loop's ``fault`` (and so in status and telemetry).
FAULT_PREFIX = "follower fault: "
POLL_S = 0.005


def follower_can_fault(follower: Any) -> bool:
    return hasattr(follower, "fault") and callable(getattr(follower, "recover", None))


class FollowerFaultWatch:
    """A thread that turns ``follower.fault`` into the loop's fault (see module docstring)."""

    def __init__(self, loop: Any, follower: Any, poll_s: float = POLL_S) -> None:
        self.loop = loop
        self.follower = follower
        self.poll_s = poll_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="follower-fault-watch", daemon=True)
        self._reported: str | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            fault = self.follower.fault
            if fault is None:
                self._reported = None
            elif fault != self._reported:
                self._reported = fault
                try:
                    self.loop.submit(lambda f=fault: self._apply(f), timeout_s=1.0)
                except Exception:  # the loop is stopping; nothing left to tell
                    return

    def _apply(self, fault: str) -> None:
        """On the loop thread, at a tick boundary."""
        loop = self.loop
        loop.engaged = False
        loop.safety.fault = (
            f"{FAULT_PREFIX}{fault}; follower stopped, leader current zeroed; "
            "send recover once the robot is safe"
        )


class RobotControlProcess(ControlProcess):
    """The control process for a real rig whose follower can fault: watches the follower
    and answers ``recover``."""

    def __init__(self, rig: Any, config: Any, task_name: str | None, sim: bool) -> None:
        super().__init__(rig, config, task_name=task_name, sim=sim)
        self.watch = FollowerFaultWatch(self.loop, rig.follower)

    def _handle(self, command: str, args: dict[str, Any]) -> dict[str, Any]:
        if command == "recover":
            return self._recover()
        return super()._handle(command, args)

    def _recover(self) -> dict[str, Any]:
        """Runs on the command thread, not the loop's: libfranka's recovery takes from a
        fraction of a second to seconds, during which the loop keeps ticking disengaged
        (the follower ignores commands until it is back)."""
        self.rig.follower.recover()

        def clear() -> None:
            fault = self.loop.safety.fault
            if fault is not None and fault.startswith(FAULT_PREFIX):
                self.loop.safety.fault = None

        self.loop.submit(clear)
        return {"recovered": True, "fault": self.loop.safety.fault}

    def run(self, max_ticks: int | None = None, ready: Any = None) -> None:
        self.watch.start()
        try:
            super().run(max_ticks=max_ticks, ready=ready)
        finally:
            self.watch.stop()
