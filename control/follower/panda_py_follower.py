"""Franka Panda (FER) follower through panda-python (``pip install 'gelloforce[panda]'``).

panda-python bundles libfranka 0.9.2, the last libfranka line that speaks to the
Panda. Its ``JointPosition`` controller is a joint impedance law running in the robot's
1 kHz callback (in C++, outside the GIL); we only move its set-point with
``set_control``. ``tau_ext_hat_filtered`` comes from the robot's own estimator.
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from gelloforce.control.follower.base import FollowerError, FollowerState, FollowerUnreachableError
from gelloforce.control.follower.franka_common import (
    FrankaConfig,
    GripperWorker,
    LibfrankaRobotState,
    TargetClipper,
    import_optional,
)
from gelloforce.control.follower.panda_constants import DOF, Q_MAX_RAD, Q_MIN_RAD

#: What libfranka 0.9.2 says when the other end speaks another version of the protocol:
#: a message of the wrong size (libfranka >= 0.10 servers: an FR3, franka-sim) or a
#: version check it refuses.
_PROTOCOL_MISMATCH = ("incorrect object size", "incompatible library version")


class _JointPositionController(Protocol):
    """What is called on ``panda_py.controllers.JointPosition``."""

    def set_control(self, q: np.ndarray) -> None: ...


class _Panda(Protocol):
    """What is called on ``panda_py.Panda`` (untyped third-party)."""

    def get_state(self) -> LibfrankaRobotState: ...
    def start_controller(self, controller: _JointPositionController) -> None: ...
    def stop_controller(self) -> None: ...
    def raise_error(self) -> None: ...


def _unreachable_reason(host: str, exc: BaseException) -> str:
    """Why ``panda_py.Panda(host)`` failed, with what to do about it."""
    if any(marker in str(exc).lower() for marker in _PROTOCOL_MISMATCH):
        return (
            f"the robot at {host} answers in another Franka protocol than panda-python's "
            f"libfranka 0.9.2 speaks (libfranka: {exc}): a Panda (FER) needs system "
            "image 4.x; an FR3 or franka-sim needs --follower fr3 (pylibfranka)"
        )
    return (
        f"could not reach the Panda at {host}: {exc} "
        "(check the cable, the address and that FCI is activated in Desk)"
    )


class PandaPyFollower:
    """The Follower protocol on a real Panda via ``panda_py.Panda``."""

    dof = DOF
    extra = "panda"
    package = "panda-python"
    joint_limits_rad = (Q_MIN_RAD, Q_MAX_RAD)
    """The Panda's (:class:`~gelloforce.control.follower.base.StatesJointLimits`)."""

    def __init__(self, config: FrankaConfig | None = None) -> None:
        self.config = config or FrankaConfig()
        self._panda: _Panda | None = None
        self._controller: _JointPositionController | None = None
        self._gripper: GripperWorker | None = None
        self._clipper: TargetClipper | None = None
        self._t0 = 0.0

    def connect(self) -> None:
        panda_py = import_optional("panda_py", self.extra, self.package)
        controllers = import_optional("panda_py.controllers", self.extra, self.package)
        libfranka = import_optional("panda_py.libfranka", self.extra, self.package)
        host = self.config.hostname
        try:
            self._panda = panda_py.Panda(host)
        except Exception as exc:  # libfranka raises NetworkException as RuntimeError
            raise FollowerUnreachableError(_unreachable_reason(host, exc)) from exc
        try:
            if self.config.use_gripper:
                self._gripper = GripperWorker(libfranka.Gripper(host), self.config)
            q = np.asarray(self._panda.get_state().q, dtype=float)
            self._clipper = TargetClipper(self.config, q)
            self._controller = controllers.JointPosition(
                stiffness=np.asarray(self.config.stiffness_nm_rad),
                damping=np.asarray(self.config.damping_nms_rad),
            )
            self._panda.start_controller(self._controller)
            self._controller.set_control(q)
        except Exception as exc:
            self.disconnect()
            raise FollowerError(f"the Panda at {host} refused control: {exc}") from exc
        self._t0 = time.monotonic()

    def _require(self) -> tuple[_Panda, _JointPositionController, TargetClipper]:
        if self._panda is None or self._controller is None or self._clipper is None:
            raise FollowerError("the Panda follower is not connected; call connect() first")
        return self._panda, self._controller, self._clipper

    def command(self, q_target_rad: np.ndarray, gripper: float) -> np.ndarray:
        panda, controller, clipper = self._require()
        q = clipper.clip(q_target_rad)
        controller.set_control(q)
        if self._gripper is not None:
            self._gripper.request(float(np.clip(gripper, 0.0, 1.0)))
        panda.raise_error()  # surface reflexes from the async controller here
        return q

    def hold(self) -> None:
        panda, controller, clipper = self._require()
        q = np.asarray(panda.get_state().q, dtype=float)
        clipper.reset(q)
        controller.set_control(q)

    def state(self) -> FollowerState:
        panda, _, _ = self._require()
        s = panda.get_state()
        return FollowerState(
            q_rad=np.asarray(s.q, dtype=float),
            dq_rad_s=np.asarray(s.dq, dtype=float),
            tau_ext_nm=np.asarray(s.tau_ext_hat_filtered, dtype=float),
            gripper=self._gripper.fraction_closed if self._gripper is not None else 0.0,
            tau_ext_true_nm=None,
            time_s=time.monotonic() - self._t0,
        )

    def disconnect(self) -> None:
        if self._panda is not None and self._controller is not None:
            self._panda.stop_controller()
        if self._gripper is not None:
            self._gripper.close()
        self._panda = self._controller = self._gripper = self._clipper = None
