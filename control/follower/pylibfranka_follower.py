"""Franka Research 3 follower through pylibfranka (``pip install 'gelloforce[fr3]'``).

pylibfranka binds libfranka >= 0.16, which supports only the FR3. It has no built-in
joint impedance controller, so a 1 kHz loop runs libfranka's joint impedance example law
on the robot's clock, in a process of its own (:mod:`gelloforce.control.follower.fr3_realtime`:
pylibfranka holds the GIL while it waits for the robot, which in this process would
starve the teleoperation loop). This class is the control process's side: it writes
the latest target into shared memory and reads the latest state from it.

Faults are states, not exceptions: when the robot reflexes, the connection drops or
the robot process stops publishing for ``stale_after_s``, :attr:`fault` says so (naming
the robot's address and libfranka's reason), ``command`` stops sending, ``state``
keeps returning the last reading, and :meth:`recover` (libfranka's automatic error
recovery in a fresh robot process) makes the follower usable again.
"""

from __future__ import annotations

import contextlib
import subprocess
import threading
import time

import numpy as np

from gelloforce.control.follower import fr3_limits
from gelloforce.control.follower import fr3_realtime as rt
from gelloforce.control.follower.base import FollowerError, FollowerState, FollowerUnreachableError
from gelloforce.control.follower.franka_common import (
    FrankaConfig,
    GripperWorker,
    TargetClipper,
    import_optional,
)
from gelloforce.control.follower.panda_constants import DOF, validate_joint_vector
from gelloforce.control.follower.shm_channel import SharedBlock
from gelloforce.control.follower.tcp_watch import ConnectionWatch

#: A robot that published nothing for this long is treated as gone (the FCI sends a
#: state every millisecond, and keeps sending after a reflex; libfranka's own timeout
#: is about a second). A safety setting, so only the follower's config changes it
#: (``FrankaConfig.state_timeout_s``, ``--robot-timeout-s``), never the environment.
STALE_AFTER_S = 0.05
#: libfranka's command connection (TCP): watched for the robot closing it.
FCI_COMMAND_PORT = 1337
#: After a reflex the robot closes the connection as libfranka raises; the robot process
#: needs a moment to publish libfranka's reason. A closed connection waits this long for
#: it before it is reported as the fault (a killed server then reads as "closed").
REASON_GRACE_S = 0.03
CONNECT_TIMEOUT_S = 20.0


class FollowerFaultError(FollowerError):
    """The robot stopped the motion (reflex) or stopped answering; the message says why."""


class PylibfrankaFollower:
    """The Follower protocol on a real FR3 via ``pylibfranka.Robot``."""

    dof = DOF
    extra = "fr3"
    package = "pylibfranka"
    joint_limits_rad = (fr3_limits.Q_MIN_RAD, fr3_limits.Q_MAX_RAD)
    """The FR3's (:class:`~gelloforce.control.follower.base.StatesJointLimits`): wider
    than the Panda's at joints 6 and 7."""

    def __init__(
        self,
        config: FrankaConfig | None = None,
        stale_after_s: float | None = None,
    ) -> None:
        self.config = config or FrankaConfig()
        #: The state-age watchdog: the argument, else the config's, else STALE_AFTER_S.
        self.stale_after_s = (
            stale_after_s
            if stale_after_s is not None
            else self.config.state_timeout_s or STALE_AFTER_S
        )
        self._block: SharedBlock | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._gripper: GripperWorker | None = None
        self._q_target = np.zeros(DOF)
        self._speed = TargetClipper(self.config, self._q_target, fr3_limits.DQ_MAX_RAD_S)
        self._last = np.zeros(rt.STATE_SIZE)
        self._fault: str | None = None
        self._closed_since: float | None = None
        self._lock = threading.Lock()
        self._t0 = 0.0
        self._connection: ConnectionWatch | None = None

    # -- life cycle ------------------------------------------------------------------------
    def connect(self) -> None:
        franka = import_optional("pylibfranka", self.extra, self.package)
        host = self.config.hostname
        self._block = SharedBlock(rt.LAYOUT)
        try:
            self._start_robot_process(recover=False)
        except FollowerError:
            self._close_block()
            raise
        if self.config.use_gripper:
            try:
                self._gripper = GripperWorker(franka.Gripper(host), self.config)
            except Exception as exc:
                self.disconnect()
                raise FollowerError(f"the FR3's gripper at {host} did not answer: {exc}") from exc
        self._t0 = time.monotonic()

    def _robot_process_command(self, settings: rt.RealtimeSettings) -> list[str]:
        """The robot process's command line (:mod:`~control.follower.fr3_realtime`)."""
        return rt.command_line(settings)

    def _start_robot_process(self, recover: bool) -> None:
        """Spawn the 1 kHz process and wait until it controls the robot (or says why not)."""
        assert self._block is not None
        host = self.config.hostname
        block = self._block
        for word in (rt.STATUS, rt.PID, rt.STOP):
            block.words[word] = 0
        block.write_text("")
        settings = rt.RealtimeSettings(
            hostname=host,
            block_name=block.name,
            stiffness_nm_rad=tuple(self.config.stiffness_nm_rad),
            damping_nms_rad=tuple(self.config.damping_nms_rad),
            recover=recover,
        )
        # A fresh interpreter, not fork: the control process has threads (IPC, gripper,
        # cameras), and nothing of it is needed there.
        process = subprocess.Popen(self._robot_process_command(settings), stdin=subprocess.DEVNULL)
        self._process = process
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while block.words[rt.STATUS] == rt.STARTING:
            if process.poll() is not None or time.monotonic() > deadline:
                break
            time.sleep(0.005)
        status = int(block.words[rt.STATUS])
        if status == rt.RUNNING:
            self._last, _ = block.state.read(timeout_s=1.0)  # a loaded machine: be patient
            self._q_target = self._last[rt.Q : rt.Q + DOF].copy()
            self._speed.reset(self._q_target)
            block.target.write(self._q_target)  # a fresh target: the process may follow it
            self._close_connection_watch()
            self._connection = ConnectionWatch(process.pid, FCI_COMMAND_PORT)
            self._fault = None
            self._closed_since = None
            return
        reason = block.read_text() or (
            "no answer" if process.poll() is None else f"exit code {process.returncode}"
        )
        self._stop_process(timeout_s=0.5)
        if reason.startswith("unreachable: "):
            raise FollowerUnreachableError(
                f"could not reach the FR3 at {host}: {reason.removeprefix('unreachable: ')} "
                "(check the cable, the address and that FCI is activated in Desk)"
            )
        raise FollowerError(f"the FR3 at {host} refused control: {reason}")

    def _stop_process(self, timeout_s: float) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        if self._block is not None:
            self._block.words[rt.STOP] = 1
        try:
            process.wait(timeout_s)
        except subprocess.TimeoutExpired:  # stuck in readOnce on a robot that went away
            process.kill()
            process.wait(2.0)

    def _close_connection_watch(self) -> None:
        if self._connection is not None:
            self._connection.close()
            self._connection = None

    def _close_block(self) -> None:
        if self._block is not None:
            self._block.close()
            self._block = None

    def disconnect(self) -> None:
        self._stop_process(timeout_s=1.0)
        self._close_connection_watch()
        if self._gripper is not None:
            self._gripper.close()
            self._gripper = None
        self._close_block()

    # -- faults -----------------------------------------------------------------------------
    @property
    def fault(self) -> str | None:
        """Why the follower stopped (names the robot's address), or None while it runs.

        Checked on every call: the robot process's reported reason, its exit, or state
        older than ``stale_after_s``. Once set it stays until :meth:`recover`.
        """
        if self._fault is not None or self._block is None:
            return self._fault
        if not self._lock.acquire(blocking=False):  # recover() is under way
            return self._fault
        try:
            self._fault = self._detect()
            if self._fault is not None and self._process is not None:
                # Never wait here (the loop's thread may be asking): a robot process that
                # reported a fault is exiting anyway, one that stopped publishing is stuck
                # (or the robot is gone), and either is killed; recover() reaps it.
                self._block.words[rt.STOP] = 1
                if self._process.poll() is None and not self._fault_reported():
                    self._process.kill()
            return self._fault
        finally:
            self._lock.release()

    def _fault_reported(self) -> bool:
        return self._block is not None and int(self._block.words[rt.STATUS]) == rt.FAULT

    def _detect(self) -> str | None:
        block, process = self._block, self._process
        host = self.config.hostname
        if block is None:
            return None
        status = int(block.words[rt.STATUS])
        if status == rt.FAULT:
            return f"the FR3 at {host} stopped the motion: {block.read_text()}"
        if process is None or process.poll() is not None or status != rt.RUNNING:
            code = None if process is None else process.returncode
            return f"the FR3 control process for {host} ended (exit code {code})"
        if self._connection is not None and self._connection.closed():
            now = time.monotonic()
            if self._closed_since is None:
                self._closed_since = now
            if now - self._closed_since < REASON_GRACE_S:
                return None  # the robot process may still say why (a reflex)
            return f"the FR3 at {host} closed the connection (robot or FCI server gone)"
        self._refresh()
        age_s = time.monotonic() - self._last[rt.T_MONO]
        if age_s > self.stale_after_s:
            return (
                f"the FR3 at {host} stopped answering: no robot state for {age_s * 1e3:.0f} ms "
                f"(limit {self.stale_after_s * 1e3:.0f} ms)"
            )
        return None

    def recover(self) -> None:
        """After a fault: libfranka's automatic error recovery, then control again.

        A fresh robot process does it (the old one has ended, and with it every
        libfranka object of the failed connection). The operator confirms first: the
        robot moves again as soon as this returns (holding its pose). Raises
        FollowerFaultError naming the address when the robot does not come back.
        """
        if self._block is None:
            raise FollowerError("the FR3 follower is not connected; call connect() first")
        with self._lock:
            if self._fault is None and self._detect() is None:
                return
            self._stop_process(timeout_s=0.5)
            try:
                self._start_robot_process(recover=True)
            except FollowerError as exc:
                self._fault = str(exc)
                raise FollowerFaultError(str(exc)) from None

    # -- the Follower protocol ------------------------------------------------------------------
    def _require(self) -> SharedBlock:
        if self._block is None:
            raise FollowerError("the FR3 follower is not connected; call connect() first")
        return self._block

    def _refresh(self) -> None:
        block = self._block
        if block is not None and self._process is not None:
            # TimeoutError: the writer died mid-write; the watchdog will see it.
            with contextlib.suppress(TimeoutError):
                self._last, _ = block.state.read()

    def command(self, q_target_rad: np.ndarray, gripper: float) -> np.ndarray:
        """Send a target (clipped to the FR3's range and its joint velocity limits, the
        rule of control/follower/target_speed.py; ``max_speed_rad_s`` may lower them).

        While faulted nothing is sent and the held target is returned.
        """
        block = self._require()
        q = fr3_limits.clip_to_joint_limits(
            validate_joint_vector("q_target_rad", q_target_rad),
            max(self.config.joint_limit_margin_rad, fr3_limits.POSITION_MARGIN_RAD),
        )
        if self.fault is not None:
            return self._q_target.copy()
        self._q_target = self._speed.limit(q)
        block.target.write(self._q_target)
        if self._gripper is not None:
            self._gripper.request(float(np.clip(gripper, 0.0, 1.0)))
        return self._q_target.copy()

    def hold(self) -> None:
        block = self._require()
        self._refresh()
        self._q_target = self._last[rt.Q : rt.Q + DOF].copy()
        self._speed.reset(self._q_target)
        if self._fault is None:
            block.target.write(self._q_target)

    def state(self) -> FollowerState:
        """The latest reading (the last one before the fault, while faulted)."""
        self._require()
        if self._fault is None:
            self._refresh()
        s = self._last
        return FollowerState(
            q_rad=s[rt.Q : rt.Q + DOF].copy(),
            dq_rad_s=s[rt.DQ : rt.DQ + DOF].copy() if self._fault is None else np.zeros(DOF),
            tau_ext_nm=s[rt.TAU_EXT : rt.TAU_EXT + DOF].copy(),
            gripper=self._gripper.fraction_closed if self._gripper is not None else 0.0,
            tau_ext_true_nm=None,
            time_s=time.monotonic() - self._t0,
        )

    def setpoint(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The robot's time (s), the joint set-point and the commanded torque of the robot
        process's last cycle: what the FCI limits are judged on."""
        self._require()
        self._refresh()
        s = self._last
        q_d, tau = s[rt.Q_D : rt.Q_D + DOF].copy(), s[rt.TAU_CMD : rt.TAU_CMD + DOF].copy()
        return float(s[rt.T_ROBOT]), q_d, tau
