"""Franka Research 3 follower through pylibfranka (``pip install 'gelloforce[fr3]'``).

pylibfranka binds libfranka >= 0.16, which supports only the FR3. It has no built-in
joint impedance controller, so a thread runs libfranka's joint impedance example law
at the robot's 1 kHz: ``start_torque_control()``, then ``readOnce`` / ``writeOnce``
with tau = K (q_d - q) - D dq + coriolis (the robot adds gravity itself). The set-point
q_d moves toward the commanded target no faster than the joint velocity limits.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from gelloforce.control.follower.base import FollowerError, FollowerState, FollowerUnreachableError
from gelloforce.control.follower.franka_common import (
    FrankaConfig,
    GripperWorker,
    TargetClipper,
    import_optional,
)
from gelloforce.control.follower.panda_constants import DOF, DQ_MAX_RAD_S, TAU_MAX_NM


class PylibfrankaFollower:
    """The Follower protocol on a real FR3 via ``pylibfranka.Robot``."""

    dof = DOF
    extra = "fr3"
    package = "pylibfranka"

    def __init__(self, config: FrankaConfig | None = None) -> None:
        self.config = config or FrankaConfig()
        self._robot: Any = None
        self._gripper: GripperWorker | None = None
        self._clipper: TargetClipper | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._state: Any = None
        self._error: BaseException | None = None
        self._q_target = np.zeros(DOF)
        self._t0 = 0.0

    def connect(self) -> None:
        franka = import_optional("pylibfranka", self.extra, self.package)
        host = self.config.hostname
        try:
            self._robot = franka.Robot(host, franka.RealtimeConfig.kIgnore)
        except Exception as exc:  # NetworkException, IncompatibleVersion...
            raise FollowerUnreachableError(
                f"could not reach the FR3 at {host}: {exc} "
                "(check the cable, the address and that FCI is activated in Desk)"
            ) from exc
        try:
            model = self._robot.load_model()
            self._state = self._robot.read_once()
            q = np.asarray(self._state.q, dtype=float)
            self._clipper = TargetClipper(self.config, q)
            self._q_target = q.copy()
            if self.config.use_gripper:
                self._gripper = GripperWorker(franka.Gripper(host), self.config)
            control = self._robot.start_torque_control()
        except Exception as exc:
            self.disconnect()
            raise FollowerError(f"the FR3 at {host} refused control: {exc}") from exc
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._control_loop, args=(franka, control, model, q), daemon=True
        )
        self._t0 = time.monotonic()
        self._thread.start()

    def _control_loop(self, franka: Any, control: Any, model: Any, q_desired: np.ndarray) -> None:
        k = np.asarray(self.config.stiffness_nm_rad, dtype=float)
        d = np.asarray(self.config.damping_nms_rad, dtype=float)
        try:
            while True:
                state, period = control.readOnce()
                dt_s = max(period.to_sec(), 0.0)
                with self._lock:
                    self._state = state
                    target = self._q_target
                rate = DQ_MAX_RAD_S * dt_s
                q_desired = q_desired + np.clip(target - q_desired, -rate, rate)
                q = np.asarray(state.q, dtype=float)
                dq = np.asarray(state.dq, dtype=float)
                coriolis = np.asarray(model.coriolis(state), dtype=float)
                tau = np.clip(k * (q_desired - q) - d * dq + coriolis, -TAU_MAX_NM, TAU_MAX_NM)
                command = franka.Torques(tau.tolist())
                if self._stop.is_set():
                    command.motion_finished = True
                    control.writeOnce(command)
                    return
                control.writeOnce(command)
        except Exception as exc:  # reflexes end the motion; report on the next call
            self._error = exc

    def _require(self) -> TargetClipper:
        if self._error is not None:
            raise FollowerError(f"the FR3 control loop stopped: {self._error}")
        if self._robot is None or self._clipper is None or self._thread is None:
            raise FollowerError("the FR3 follower is not connected; call connect() first")
        return self._clipper

    def command(self, q_target_rad: np.ndarray, gripper: float) -> np.ndarray:
        q = self._require().clip(q_target_rad)
        with self._lock:
            self._q_target = q
        if self._gripper is not None:
            self._gripper.request(float(np.clip(gripper, 0.0, 1.0)))
        return q.copy()

    def hold(self) -> None:
        clipper = self._require()
        with self._lock:
            q = np.asarray(self._state.q, dtype=float)
            self._q_target = q
        clipper.q_target_rad = q.copy()

    def state(self) -> FollowerState:
        self._require()
        with self._lock:
            s = self._state
        return FollowerState(
            q_rad=np.asarray(s.q, dtype=float),
            dq_rad_s=np.asarray(s.dq, dtype=float),
            tau_ext_nm=np.asarray(s.tau_ext_hat_filtered, dtype=float),
            gripper=self._gripper.fraction_closed if self._gripper is not None else 0.0,
            tau_ext_true_nm=None,
            time_s=time.monotonic() - self._t0,
        )

    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._gripper is not None:
            self._gripper.close()
        self._robot = self._gripper = self._clipper = self._thread = None
