"""Safety supervision of the teleoperation loop: alignment, ramp-in, watchdog, e-stop.

The rule is that every refusal and every fault carries a sentence saying why, because
the person at the robot needs to know whether to move the leader, check a cable or
reset the e-stop. The arm's joint limits are enforced again here on the target,
independently of the follower adapter, as defence in depth: the follower's own
(``StatesJointLimits``: the FR3's are not the Panda's), else the Panda's datasheet ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gelloforce.control.follower.panda_constants import Q_MAX_RAD, Q_MIN_RAD


@dataclass
class SafetyConfig:
    """Thresholds of :class:`SafetySupervisor`."""

    #: Largest per-joint |q_leader - q_follower| at which engaging is allowed (GELLO: 0.8).
    align_tolerance_rad: float = 0.8
    #: Time over which the follower target and the feedback gain ramp in after engaging.
    ramp_s: float = 1.0
    #: Consecutive failed leader reads after which the loop faults.
    max_consecutive_bus_failures: int = 3
    #: Absolute external torque (Nm, any joint) that trips a fault: a collision.
    tau_ext_fault_nm: float = 60.0

    def __post_init__(self) -> None:
        if self.align_tolerance_rad <= 0 or self.ramp_s < 0:
            raise ValueError("align_tolerance_rad must be > 0 and ramp_s >= 0")
        if self.max_consecutive_bus_failures < 1:
            raise ValueError("max_consecutive_bus_failures must be >= 1")


class EngageRefused(RuntimeError):
    """Engaging was refused; the message says why."""


@dataclass
class SafetySupervisor:
    """Tracks alignment, the engage ramp, bus health and the e-stop latch."""

    config: SafetyConfig
    #: The joint range targets are clipped to: the follower's (``TeleopLoop`` passes
    #: it), the Panda's when nothing says otherwise.
    q_min_rad: np.ndarray = field(default_factory=lambda: Q_MIN_RAD)
    q_max_rad: np.ndarray = field(default_factory=lambda: Q_MAX_RAD)
    estopped: bool = field(default=False, init=False)
    fault: str | None = field(default=None, init=False)
    consecutive_bus_failures: int = field(default=0, init=False)
    _ramp_elapsed_s: float = field(default=0.0, init=False)
    _ramp_from: np.ndarray | None = field(default=None, init=False)

    def check_alignment(self, q_leader: np.ndarray, q_follower: np.ndarray) -> None:
        """Raise :class:`EngageRefused` naming the joints that are too far apart."""
        if self.estopped:
            raise EngageRefused("e-stop is active; clear it before engaging")
        if self.fault:
            raise EngageRefused(f"loop is faulted ({self.fault}); clear the fault first")
        err = np.abs(np.asarray(q_leader) - np.asarray(q_follower))
        bad = [
            f"joint {j + 1} off by {e:.2f} rad"
            for j, e in enumerate(err)
            if e > self.config.align_tolerance_rad
        ]
        if bad:
            raise EngageRefused(
                "leader and follower are not aligned: "
                + ", ".join(bad)
                + f" (tolerance {self.config.align_tolerance_rad:.2f} rad); move the leader to the follower's pose"
            )

    def start_ramp(self, q_follower: np.ndarray) -> None:
        self._ramp_elapsed_s = 0.0
        self._ramp_from = np.asarray(q_follower, dtype=float).copy()

    def ramp(self, q_leader: np.ndarray, dt_s: float) -> tuple[np.ndarray, float]:
        """Follower target and feedback gain factor (0..1) during the engage ramp."""
        self._ramp_elapsed_s += dt_s
        if self._ramp_from is None or self.config.ramp_s == 0:
            return np.asarray(q_leader, dtype=float), 1.0
        s = min(self._ramp_elapsed_s / self.config.ramp_s, 1.0)
        # Smoothstep: zero velocity at both ends of the ramp.
        w = s * s * (3 - 2 * s)
        target = (1 - w) * self._ramp_from + w * np.asarray(q_leader, dtype=float)
        if s >= 1.0:
            self._ramp_from = None
        return target, w

    def clip_target(self, q_target: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(q_target, self.q_min_rad), self.q_max_rad)

    def bus_ok(self) -> None:
        self.consecutive_bus_failures = 0

    def bus_failed(self, reason: str) -> bool:
        """Count a failed read; returns True when the watchdog trips (and sets the fault)."""
        self.consecutive_bus_failures += 1
        if self.consecutive_bus_failures >= self.config.max_consecutive_bus_failures:
            self.fault = (
                f"leader stopped answering ({self.consecutive_bus_failures} failed reads: "
                f"{reason}); follower holding, leader current zeroed"
            )
            return True
        return False

    def check_contact(self, tau_ext_nm: np.ndarray) -> bool:
        peak = float(np.max(np.abs(tau_ext_nm)))
        if peak > self.config.tau_ext_fault_nm:
            joint = int(np.argmax(np.abs(tau_ext_nm))) + 1
            self.fault = (
                f"external torque {peak:.1f} Nm on joint {joint} exceeds "
                f"{self.config.tau_ext_fault_nm:.0f} Nm (collision); follower holding"
            )
            return True
        return False

    def estop(self) -> None:
        self.estopped = True

    def clear(self) -> None:
        """Clear e-stop and fault (the operator acknowledged them)."""
        self.estopped = False
        self.fault = None
        self.consecutive_bus_failures = 0
