"""The force-position teleoperation loop: one implementation for every clock and rig.

Each tick (docs/control.md, "The loop"): read the leader (one sync read) → command the follower →
advance whatever is simulated by exactly one period → read the follower → condition
``tau_ext``, apply the feedback law, shape and guard the result → write leader goal
current (one sync write) → hand the tick's sample to listeners (recorder, telemetry).
The contact reaches the leader in the same tick that the follower measured it.

Commands (engage, e-stop, set controller/k_f) may come from another thread (the IPC
server); they are queued and applied at the start of the next tick so the loop's state
only ever changes at a tick boundary. A follower that can fault
(:class:`~control.follower.base.FaultReporting`, the FR3) is asked for its fault at
the same point: a robot reflex or a robot that stopped answering disengages the loop
and becomes its fault in that tick, so the leader's goal current is zero from that
tick on and no stale target is sent.
"""

from __future__ import annotations

import contextlib
import gc
import queue
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar, cast

import numpy as np

from gelloforce.control.clock import RealTimeClock, SteppedClock
from gelloforce.control.dynamixel.errors import DynamixelError
from gelloforce.control.feedback.compensation import (
    CompensationConfig,
    LeaderCompensation,
    build_compensation,
)
from gelloforce.control.feedback.conditioning import ConditioningConfig, TorqueConditioner
from gelloforce.control.feedback.gain_limits import DEFAULT_K_F, K_F_LIMITS, KfLimits
from gelloforce.control.feedback.laws import FeedbackLaw
from gelloforce.control.feedback.passivity import PassivityGuard
from gelloforce.control.feedback.registry import LawInputs, law_spec
from gelloforce.control.follower.base import FaultReporting, Follower, StatesJointLimits
from gelloforce.control.leader import Leader, LeaderState, LeaderUnavailable
from gelloforce.control.rig import Advanceable, Rig
from gelloforce.control.safety import EngageRefused, SafetyConfig, SafetySupervisor

#: The stable maximum of k_f without the passivity guard (control/feedback/gain_limits.py).
K_F_SAFE_MAX = K_F_LIMITS.stable_max


#: How a follower's fault reads in the loop's ``fault`` (status, telemetry, the console).
FOLLOWER_FAULT_PREFIX = "follower fault: "


def _joint_limits(follower: Follower) -> tuple[np.ndarray, ...]:
    """The range the safety clip holds targets to: the follower's, when it states one;
    none stated leaves the supervisor's default, the Panda's."""
    if isinstance(follower, StatesJointLimits):
        q_min, q_max = (np.asarray(limit, dtype=float) for limit in follower.joint_limits_rad)
        if (
            q_min.shape != (follower.dof,)
            or q_max.shape != (follower.dof,)
            or np.any(q_min >= q_max)
        ):
            raise ValueError(f"{type(follower).__name__} states invalid joint limits")
        return (q_min, q_max)
    return ()


@dataclass
class LoopConfig:
    """Settings of :class:`TeleopLoop`."""

    rate_hz: float = 50.0
    controller: str = "fp"
    k_f: float = DEFAULT_K_F
    #: Upper bound accepted by set_kf; above the stable maximum only with the passivity
    #: guard (control/feedback/gain_limits.py).
    k_f_max: float = K_F_LIMITS.hard_max
    passivity_guard: bool = True
    #: Free-motion time whose tau_ext calibrates bias and deadband at start-up: a time,
    #: so that a 500 Hz loop averages as long as a 50 Hz one (25 ticks at 50 Hz).
    bias_calibration_s: float = 0.5
    conditioning: ConditioningConfig = field(default_factory=ConditioningConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    #: Leader compensation (issue 17): gravity, friction, limits added to the feedback.
    compensation: bool = False
    compensation_terms: CompensationConfig = field(default_factory=CompensationConfig)

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        law_spec(self.controller)  # an unknown name is refused, listing the known ones
        self.k_f_limits.check(self.k_f, passivity_guard=True)
        if self.bias_calibration_ticks < 2:
            raise ValueError(
                f"bias_calibration_s {self.bias_calibration_s:g} is under 2 ticks at "
                f"{self.rate_hz:g} Hz"
            )

    @property
    def bias_calibration_ticks(self) -> int:
        """Ticks of :attr:`bias_calibration_s` at :attr:`rate_hz` (what the loop counts;
        rollouts and demonstrations also hold this long before engaging)."""
        return round(self.bias_calibration_s * self.rate_hz)

    @property
    def k_f_limits(self) -> KfLimits:
        """This loop's limits: the project's, with its own hard maximum."""
        return KfLimits(stable_max=min(K_F_LIMITS.stable_max, self.k_f_max), hard_max=self.k_f_max)


@dataclass
class LoopSample:
    """Everything that happened in one tick: what the recorder and telemetry see."""

    tick: int
    t_s: float
    q_leader: np.ndarray
    dq_leader: np.ndarray
    gripper_leader: float
    leader_present_current_ma: np.ndarray
    """Present Current of each leader servo (mA), read at the start of the tick."""
    leader_goal_current_ma: np.ndarray
    """Goal current this tick wrote to each leader servo (mA): the feedback actually sent,
    after conversion and rounding to the servo's current unit (zeros when none is sent)."""
    q_follower: np.ndarray
    dq_follower: np.ndarray
    gripper_follower: float
    q_target: np.ndarray
    tau_ext: np.ndarray
    tau_ext_true: np.ndarray | None
    tau_leader: np.ndarray
    engaged: bool
    estop: bool
    fault: str | None
    controller: str
    k_f: float
    stage_s: dict[str, float]
    tau_compensation: np.ndarray | None = None
    """What leader compensation added to ``tau_leader`` this tick (Nm); None when off."""


Listener = Callable[[LoopSample], None]
#: Where a submitted command's result (ok, value or exception) comes back: (True, what
#: ``fn`` returned) or (False, the exception it raised).
_Reply = queue.SimpleQueue[tuple[bool, object]]
_T = TypeVar("_T")


class TeleopLoop:
    """Leader → follower → feedback, under a real-time or a stepped clock."""

    def __init__(
        self,
        leader: Leader,
        follower: Follower,
        config: LoopConfig | None = None,
        clock: RealTimeClock | SteppedClock | None = None,
        simulated: Sequence[Advanceable] = (),
        follower_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        leader_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        leader_length_scale: float = 1.0,
    ) -> None:
        self.leader = leader
        self.follower = follower
        self.config = config or LoopConfig()
        self.clock = clock or SteppedClock(self.config.rate_hz)
        self.simulated = list(simulated)
        self._jacobians = (follower_jacobian, leader_jacobian, leader_length_scale)
        self.safety = SafetySupervisor(self.config.safety, *_joint_limits(follower))
        saturation = leader.max_torque_nm()
        self.conditioner = TorqueConditioner(self.config.conditioning, saturation_nm=saturation)
        self.guard = PassivityGuard()
        self.law: FeedbackLaw = self._make_law(self.config.controller, self.config.k_f)
        self.listeners: list[Listener] = []
        self.engaged = False
        self.tick_count = 0
        self.bus_errors = 0
        self.last_sample: LoopSample | None = None
        self._commands: queue.SimpleQueue[tuple[Callable[[], object], _Reply]] = queue.SimpleQueue()
        self._bias_samples: list[np.ndarray] = []
        self._bias_done = False
        self._last_leader: LeaderState | None = None
        self._gain = 0.0
        self._faulting = follower if isinstance(follower, FaultReporting) else None
        self._follower_fault: str | None = None
        # -- leader compensation (issue 17): None while off
        self.compensation: LeaderCompensation | None = None
        self._compensation_built: LeaderCompensation | None = None
        if self.config.compensation:
            self.set_compensation(True)

    @property
    def can_recover(self) -> bool:
        """Whether the follower reports faults (and so ``recover`` means something)."""
        return self._faulting is not None

    @classmethod
    def for_rig(
        cls,
        rig: Rig,
        config: LoopConfig | None = None,
        clock: RealTimeClock | SteppedClock | None = None,
    ) -> TeleopLoop:
        """The loop on a rig (simulated or real): its leader, follower, simulated parts and
        the Jacobians ``fp_jacobian`` needs, all taken from the rig."""
        return cls(
            rig.leader,
            rig.follower,
            config,
            clock=clock,
            simulated=rig.simulated,
            follower_jacobian=rig.follower_jacobian,
            leader_jacobian=rig.leader_jacobian,
            leader_length_scale=rig.length_scale,
        )

    # -- configuration -----------------------------------------------------------------
    def _make_law(self, name: str, k_f: float) -> FeedbackLaw:
        spec = law_spec(name)
        j_f, j_l, scale = self._jacobians
        inputs = LawInputs(
            k_f=k_f if spec.has_gain else 0.0,
            follower_jacobian=j_f,
            leader_jacobian=j_l,
            length_scale=scale,
        )
        return spec.make(inputs)

    @property
    def k_f(self) -> float:
        return self.config.k_f

    @property
    def controller(self) -> str:
        return self.config.controller

    # -- commands (thread-safe: queued, applied at the next tick) ----------------------
    def submit(self, fn: Callable[[], _T], timeout_s: float = 2.0, what: str = "") -> _T:
        """Run ``fn`` on the loop thread at the next tick boundary and return its result.

        Raises:
            TimeoutError: no result within ``timeout_s`` (the loop is stalled, or ``fn``
                is still running: it is not cancelled), naming ``what``.
        """
        reply: _Reply = queue.SimpleQueue()
        self._commands.put((fn, reply))
        try:
            ok, value = reply.get(timeout=timeout_s)
        except queue.Empty:
            raise TimeoutError(
                f"the control loop did not carry out {what or 'the command'} within "
                f"{timeout_s:g} s (it was not cancelled and may still complete)"
            ) from None
        if not ok:
            raise cast(Exception, value)
        return cast(_T, value)  # what ``fn`` returned: see ``_drain_commands``

    def _drain_commands(self) -> None:
        while True:
            try:
                fn, reply = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                reply.put((True, fn()))
            except Exception as exc:  # returned to the caller, never kills the loop
                reply.put((False, exc))

    def engage(self) -> None:
        """Start teleoperation if leader and follower are aligned (else EngageRefused)."""
        if self.engaged:
            return
        if self._last_leader is None:
            raise EngageRefused("no leader reading yet; is the leader connected?")
        q_f = self.follower.state().q_rad
        self.safety.check_alignment(self._last_leader.q_rad, q_f)
        self.safety.start_ramp(q_f)
        self.conditioner.reset()
        self.guard.reset()
        self.engaged = True

    def disengage(self) -> None:
        if self.engaged:
            self.follower.hold()
        self.engaged = False

    def estop(self) -> None:
        self.safety.estop()
        self.engaged = False
        self.follower.hold()
        self._zero_leader()

    def clear_estop(self) -> None:
        self.safety.clear()

    def set_controller(self, name: str) -> None:
        self.law = self._make_law(name, self.config.k_f)
        self.config.controller = name
        self.conditioner.reset()
        self.guard.reset()

    def set_kf(self, k_f: float) -> None:
        k_f = float(k_f)
        self.config.k_f_limits.check(k_f, self.config.passivity_guard)
        self.config.k_f = k_f
        # Built again by its descriptor (laws are stateless), so a law maps k_f its own way.
        self.law = self._make_law(self.config.controller, k_f)

    def clear_follower_fault(self) -> None:
        """After the follower's ``recover``: the loop's follower fault is cleared, unless
        the follower still reports one."""
        if self._faulting is not None and self._faulting.fault is not None:
            return
        fault = self.safety.fault
        if fault is not None and fault.startswith(FOLLOWER_FAULT_PREFIX):
            self.safety.fault = None
        self._follower_fault = None

    def prepare_compensation(self) -> LeaderCompensation:
        """Build leader compensation once, from the leader's calibration, without switching it on.

        Building loads the leader model (Pinocchio, URDF) and bounds the barrier gains:
        tens of milliseconds, a missed tick at 50 Hz. The control process calls this on its
        command thread, so that the switch itself, on the loop thread, costs nothing.
        """
        if self._compensation_built is None:
            calibration = getattr(self.leader, "calibration", None)
            self._compensation_built = build_compensation(
                self.config.compensation_terms, calibration, self.clock.period_s
            )
        return self._compensation_built

    def set_compensation(self, on: bool) -> None:
        """Switch leader compensation on or off (built on first use, see prepare_compensation)."""
        self.compensation = self.prepare_compensation() if on else None
        if self.compensation is not None:
            self.compensation.reset()
        self.config.compensation = bool(on)

    def _compensate(
        self, tau_feedback: np.ndarray, leader_state: LeaderState
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Feedback plus compensation (clipped); nothing is added under e-stop or a fault."""
        if self.compensation is None or self.safety.estopped or self.safety.fault:
            return tau_feedback, None
        tau = self.compensation.add_to(
            tau_feedback, leader_state.q_rad, leader_state.dq_rad_s, self.conditioner.saturation_nm
        )
        return tau, tau - tau_feedback

    # -- the tick ------------------------------------------------------------------------
    def _watch_follower(self) -> None:
        """While the follower is faulted: disengaged, and its fault is the loop's fault.

        Checked every tick, not only when the fault appears, so that clearing the loop's
        fault (``clear_estop``) while the robot is still faulted does not allow engage.
        """
        if self._faulting is None:
            return
        fault = self._faulting.fault
        self._follower_fault = fault
        if fault is None:
            return
        self.engaged = False
        if not (self.safety.fault or "").startswith(FOLLOWER_FAULT_PREFIX):
            self.safety.fault = (
                f"{FOLLOWER_FAULT_PREFIX}{fault}; follower stopped, leader current zeroed; "
                "send recover once the robot is safe"
            )

    def _zero_leader(self) -> None:
        # If the bus is what failed, the servos' Bus Watchdog zeroes them by itself.
        with contextlib.suppress(DynamixelError):
            self.leader.zero_torque()

    def tick(self) -> LoopSample:
        dt = self.clock.period_s
        stages: dict[str, float] = {}
        t0 = time.perf_counter()
        self._drain_commands()
        self._watch_follower()
        t_read = time.perf_counter()
        # Commands and the follower's fault check are timed apart from the leader read:
        # both once hid inside "leader_read" (the FR3's connection check took 5 ms).
        stages["commands_and_watch"] = t_read - t0

        # 1. leader
        bus_fault = False
        leader_state: LeaderState | None
        try:
            leader_state = self.leader.read()
            self.safety.bus_ok()
            self._last_leader = leader_state
        except (DynamixelError, LeaderUnavailable) as exc:
            self.bus_errors += 1
            tripped = self.safety.bus_failed(str(exc))
            if tripped and self.engaged:
                self.engaged = False
                self.follower.hold()
            bus_fault = True
            leader_state = self._last_leader
        t1 = time.perf_counter()
        stages["leader_read"] = t1 - t_read

        # 2. follower command
        q_target = self.follower.state().q_rad if leader_state is None else leader_state.q_rad
        gain = 0.0
        if self.engaged and leader_state is not None and not bus_fault:
            target, gain = self.safety.ramp(leader_state.q_rad, dt)
            q_target = self.follower.command(self.safety.clip_target(target), leader_state.gripper)
        t2 = time.perf_counter()
        stages["follower_command"] = t2 - t1

        # 3. simulation
        for item in self.simulated:
            item.advance(dt)
        t3 = time.perf_counter()
        stages["simulation"] = t3 - t2

        # 4. follower state
        fs = self.follower.state()
        if not self._bias_done:
            self._bias_samples.append(fs.tau_ext_nm.copy())
            if len(self._bias_samples) >= self.config.bias_calibration_ticks:
                self.conditioner.calibrate(np.asarray(self._bias_samples))
                self._bias_done = True
        if self.engaged and self.safety.check_contact(fs.tau_ext_nm):
            self.engaged = False
            self.follower.hold()
        t4 = time.perf_counter()
        stages["follower_state"] = t4 - t3

        # 5. feedback
        tau_leader = np.zeros(7)
        present_ma = np.zeros(8) if leader_state is None else leader_state.current_ma
        goal_ma = np.zeros_like(present_ma)
        if leader_state is not None:
            tau_in = self.conditioner.condition_input(fs.tau_ext_nm, dt)
            if self.engaged and self._bias_done:
                raw = gain * self.law.leader_torque(tau_in, leader_state.q_rad, fs.q_rad)
                tau_leader = self.conditioner.shape_output(raw, leader_state.dq_rad_s, dt)
                if self.config.passivity_guard:
                    tau_leader = self.guard.apply(tau_leader, leader_state.dq_rad_s, dt)
                    saturation = self.conditioner.saturation_nm
                    tau_leader = np.minimum(np.maximum(tau_leader, -saturation), saturation)
        t5 = time.perf_counter()
        stages["feedback"] = t5 - t4
        # -- leader compensation (issue 17): added to the feedback, then the shared clip
        tau_compensation = None
        if self.compensation is not None and leader_state is not None and not bus_fault:
            tau_leader, tau_compensation = self._compensate(tau_leader, leader_state)
            t5, started = time.perf_counter(), t5
            stages["compensation"] = t5 - started

        # 6. leader write (on a failed read, still try to zero the servos that can hear us)
        if bus_fault:
            self._zero_leader()
        else:
            try:
                if np.any(tau_leader):
                    goal_ma = np.asarray(self.leader.command_torque(tau_leader), dtype=float)
                else:
                    self.leader.zero_torque()
            except DynamixelError as exc:
                self.bus_errors += 1
                if self.safety.bus_failed(str(exc)) and self.engaged:
                    self.engaged = False
                    self.follower.hold()
        t6 = time.perf_counter()
        stages["leader_write"] = t6 - t5

        sample = LoopSample(
            tick=self.tick_count,
            t_s=self.clock.tick_time(self.tick_count),
            q_leader=np.zeros(7) if leader_state is None else leader_state.q_rad,
            dq_leader=np.zeros(7) if leader_state is None else leader_state.dq_rad_s,
            gripper_leader=0.0 if leader_state is None else leader_state.gripper,
            leader_present_current_ma=present_ma,
            leader_goal_current_ma=goal_ma,
            q_follower=fs.q_rad,
            dq_follower=fs.dq_rad_s,
            gripper_follower=fs.gripper,
            q_target=np.asarray(q_target, dtype=float),
            tau_ext=fs.tau_ext_nm,
            tau_ext_true=fs.tau_ext_true_nm,
            tau_leader=tau_leader,
            engaged=self.engaged,
            estop=self.safety.estopped,
            fault=self.safety.fault,
            controller=self.config.controller,
            k_f=self.config.k_f,
            stage_s=stages,
            tau_compensation=tau_compensation,
        )
        for listener in self.listeners:
            listener(sample)
        stages["listeners"] = time.perf_counter() - t6
        self.last_sample = sample
        self.tick_count += 1
        return sample

    def run(self, should_stop: Callable[[], bool], max_ticks: int | None = None) -> None:
        """Tick under the configured clock until ``should_stop()`` or ``max_ticks``.

        Everything allocated during set-up (models, meshes, the SDK) is moved out of the
        garbage collector's view first (``gc.freeze``): a full collection walking those
        objects takes milliseconds, which at 500 Hz is a missed tick.
        """
        gc.collect()
        gc.freeze()
        self.clock.start()
        try:
            while not should_stop() and (max_ticks is None or self.tick_count < max_ticks):
                self.tick()
                self.clock.wait()
        finally:
            self.clock.stop()  # the real-time clock hands back the thread's scheduling

    @property
    def bias_calibrated(self) -> bool:
        """Whether the free-motion bias and deadband of ``tau_ext`` are calibrated yet."""
        return self._bias_done
