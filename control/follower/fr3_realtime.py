"""The FR3's 1 kHz torque loop, in a process of its own.

pylibfranka's blocking ``readOnce`` holds the GIL while it waits for the robot's next
state, so a 1 kHz loop in the control process starves the 50 Hz teleoperation loop
(measured: 42 Hz, GELLO reads 0.8 -> 11.6 ms). Here it runs in a spawned process that
shares nothing with the control process but a :class:`~control.follower.shm_channel.SharedBlock`:
the control process writes the latest joint target, this process writes the latest
robot state, neither waits for the other.

Each cycle: read the state, move the set-point towards the target within the FR3's
limits (:class:`~control.follower.rate_limiter.SetpointLimiter`), joint impedance
``tau = K (q_d - q) - D dq + coriolis`` (the robot adds gravity itself), torque rate and
range limited (:class:`~control.follower.rate_limiter.TorqueRateLimiter`), write it.

A libfranka exception (a reflex, a lost connection) ends the motion: its reason goes
into the block as text, the status word says FAULT, and the process exits. Nothing of
the exception is kept (its traceback would hold the connection open).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from gelloforce.control.follower.rate_limiter import SetpointLimiter, TorqueRateLimiter
from gelloforce.control.follower.shm_channel import Layout, SharedBlock

if TYPE_CHECKING:
    from gelloforce.control.follower.franka_common import LibfrankaRobotState

    class _Duration(Protocol):
        def to_sec(self) -> float: ...

    class _RobotState(LibfrankaRobotState, Protocol):
        """What is read of ``pylibfranka.RobotState`` (untyped third-party)."""

        @property
        def time(self) -> _Duration: ...
        @property
        def control_command_success_rate(self) -> float: ...


DOF = 7

# Robot -> control: one seqlocked vector.
T_MONO, T_ROBOT, TICKS, SUCCESS = 0, 1, 2, 3
Q, DQ, TAU_EXT, Q_D, TAU_CMD = (4 + i * DOF for i in range(5))
STATE_SIZE = 4 + 5 * DOF
LAYOUT = Layout(state=STATE_SIZE, target=DOF)

# int64 words. STATUS, PID: written by the robot process; STOP: by control.
STATUS, PID, STOP = 0, 1, 2
STARTING, RUNNING, FAULT, STOPPED = 0, 1, 2, 3
STATUS_NAMES = {STARTING: "starting", RUNNING: "running", FAULT: "fault", STOPPED: "stopped"}


@dataclass(frozen=True)
class RealtimeSettings:
    """What the robot process needs; plain values, passed once as JSON on its command line."""

    hostname: str
    block_name: str
    stiffness_nm_rad: tuple[float, ...]
    damping_nms_rad: tuple[float, ...]
    recover: bool = False
    """Run libfranka's automatic error recovery before starting (after a reflex)."""

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> RealtimeSettings:
        raw = json.loads(text)
        for key in ("stiffness_nm_rad", "damping_nms_rad"):
            raw[key] = tuple(raw[key])
        return cls(**raw)


def command_line(settings: RealtimeSettings) -> list[str]:
    """How the control process starts this module (a plain subprocess: nothing of the
    parent, not even its ``__main__``, is imported again)."""
    return [sys.executable, "-m", "gelloforce.control.follower.fr3_realtime", settings.to_json()]


class ImpedanceCycle:
    """What one 1 kHz cycle computes, and nothing else (libfranka's rule: the callback
    only computes): the set-point moved towards the target within the FR3's limits,
    joint impedance plus Coriolis, the torque's rate and range limited.

    A class so that the cycle is one unit to read and to test; :func:`run` takes the
    class, which is how a test's robot process (``tests/control/follower/``) adds what
    only a test does without a flag for it here."""

    def __init__(self, settings: RealtimeSettings, q: np.ndarray) -> None:
        self.setpoint = SetpointLimiter(q)
        self.limiter = TorqueRateLimiter()
        self.k = np.asarray(settings.stiffness_nm_rad, dtype=float)
        self.d = np.asarray(settings.damping_nms_rad, dtype=float)

    def torque(
        self, target: np.ndarray, q: np.ndarray, dq: np.ndarray, coriolis: np.ndarray, dt_s: float
    ) -> np.ndarray:
        """The torque to send this cycle; :attr:`setpoint` holds the set-point it used."""
        q_d = self.setpoint.step(target, dt_s)
        return self.limiter.step(self.k * (q_d - q) - self.d * dq + coriolis)


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".strip()


def run(settings: RealtimeSettings, cycle: type[ImpedanceCycle] = ImpedanceCycle) -> None:
    """Process entry point: connect, run the torque loop until STOP or a fault."""
    import os

    block = SharedBlock(LAYOUT, name=settings.block_name)
    block.words[PID] = os.getpid()
    reason = None
    try:
        reason = _connect_and_run(settings, block, cycle)
    except BaseException as exc:  # everything becomes the fault's text
        reason = _describe(exc)
        del exc  # the traceback holds libfranka's objects, and with them the connection
    finally:
        if reason:
            block.write_text(reason)
            block.words[STATUS] = FAULT
        else:
            block.words[STATUS] = STOPPED
        block.close()


#: SCHED_FIFO priority asked for (libfranka's kEnforce asks for real-time scheduling too;
#: pylibfranka runs here with kIgnore so that a machine without it still works).
RT_PRIORITY = 80


def _raise_priority() -> str:
    """Best effort: real-time scheduling, else a better nice value; says which it got.

    The 1 kHz loop waits on the robot most of the time, so a real-time class costs the
    rest of the machine little and keeps a loaded machine from delaying its replies."""
    import os

    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(RT_PRIORITY))
        return f"SCHED_FIFO {RT_PRIORITY}"
    except (OSError, AttributeError):
        pass
    try:
        os.nice(-10)
        return "nice -10"
    except OSError:
        return "default scheduling"


def _connect_and_run(
    settings: RealtimeSettings, block: SharedBlock, cycle_type: type[ImpedanceCycle]
) -> str | None:
    import pylibfranka as franka

    _raise_priority()

    try:
        robot = franka.Robot(settings.hostname, franka.RealtimeConfig.kIgnore)
    except Exception as exc:
        return f"unreachable: {_describe(exc)}"
    if settings.recover:
        robot.automatic_error_recovery()
    model = robot.load_model()
    state = robot.read_once()
    q = np.asarray(state.q, dtype=float)
    cycle = cycle_type(settings, q)
    out = np.zeros(STATE_SIZE)
    _publish(block, out, state, 0, cycle.setpoint.q, cycle.limiter.tau)
    # Targets written before this process started (a previous connection's) are stale:
    # hold the measured pose until the control process writes a new one.
    stale_seq = block.target.sequence
    target = q.copy()
    import os

    parent = os.getppid()
    control = robot.start_torque_control()
    block.words[STATUS] = RUNNING
    ticks = 0
    try:
        while True:
            state, period = control.readOnce()
            ticks += 1
            if block.target.sequence != stale_seq:
                latest = block.target.try_read()  # None mid-write: keep the last target
                if latest is not None:
                    target = latest[0]
            q = np.asarray(state.q, dtype=float)
            dq = np.asarray(state.dq, dtype=float)
            coriolis = np.asarray(model.coriolis(state), dtype=float)
            tau = cycle.torque(target, q, dq, coriolis, period.to_sec() or 1e-3)
            command = franka.Torques(tau.tolist())
            # A control process that died without saying so must not leave the arm
            # following its last target: end the motion (checked every 50 ms).
            stop = bool(block.words[STOP]) or (ticks % 50 == 0 and os.getppid() != parent)
            command.motion_finished = stop
            control.writeOnce(command)
            _publish(block, out, state, ticks, cycle.setpoint.q, tau)
            if stop:
                return None
    finally:
        # Drop every libfranka object before the process reports and exits.
        del control, model
        with contextlib.suppress(Exception):
            robot.stop()
        del robot


def _publish(
    block: SharedBlock,
    out: np.ndarray,
    state: _RobotState,
    ticks: int,
    q_d: np.ndarray,
    tau: np.ndarray,
) -> None:
    out[T_MONO] = time.monotonic()
    out[T_ROBOT] = state.time.to_sec()
    out[TICKS] = ticks
    out[SUCCESS] = state.control_command_success_rate
    out[Q : Q + DOF] = state.q
    out[DQ : DQ + DOF] = state.dq
    out[TAU_EXT : TAU_EXT + DOF] = state.tau_ext_hat_filtered
    out[Q_D : Q_D + DOF] = q_d
    out[TAU_CMD : TAU_CMD + DOF] = tau
    block.state.write(out)


if __name__ == "__main__":
    run(RealtimeSettings.from_json(sys.argv[1]))
