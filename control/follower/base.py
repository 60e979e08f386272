"""The Follower interface the control loop drives: a simulated or a real Franka arm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


class FollowerError(RuntimeError):
    """A follower could not be created, reached or commanded (the message says why)."""


class FollowerNotInstalledError(FollowerError):
    """The Python package a real follower needs is missing (names the pip extra)."""


class FollowerUnreachableError(FollowerError):
    """The robot did not answer at the configured address (names the address)."""


@dataclass(frozen=True, slots=True)
class FollowerState:
    """One reading of the follower, in SI units."""

    q_rad: np.ndarray
    """(7,) measured joint angles."""
    dq_rad_s: np.ndarray
    """(7,) measured joint velocities."""
    tau_ext_nm: np.ndarray
    """(7,) estimated external torque, Franka convention: the torque the robot applies
    to the environment (``tau_ext_hat_filtered`` on a real arm)."""
    gripper: float
    """0 open .. 1 closed."""
    tau_ext_true_nm: np.ndarray | None
    """(7,) exact contact torque in the same convention; simulation only, None on a robot."""
    time_s: float
    """Follower clock (simulation time, or seconds since connect on a robot)."""


@runtime_checkable
class Follower(Protocol):
    """What every follower offers. ``command`` returns the target actually used."""

    dof: int

    def connect(self) -> None: ...
    def command(self, q_target_rad: np.ndarray, gripper: float) -> np.ndarray: ...
    def hold(self) -> None: ...
    def state(self) -> FollowerState: ...
    def disconnect(self) -> None: ...


@runtime_checkable
class SimulatedFollower(Follower, Protocol):
    """A follower whose time the caller advances (stepped clock) and that can render."""

    def advance(self, dt_s: float) -> None: ...
    def render(self, camera: str, width: int, height: int) -> np.ndarray: ...
    def reset(self, q_rad: np.ndarray | None = None) -> None: ...


@runtime_checkable
class StatesJointLimits(Protocol):
    """A follower that says its arm's joint range, which the loop's safety clip then
    enforces (``control/safety.py``) instead of the Panda's: an FR3's joint 6 reaches
    4.52 rad, a Panda's 3.75, so a Panda clip would cut an FR3's range short."""

    @property
    def joint_limits_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """(q_min, q_max), each (dof,), from the arm's datasheet."""
        ...


@runtime_checkable
class FaultReporting(Protocol):
    """A follower that can fault (a robot's reflex, a lost connection) and recover.

    While faulted it keeps answering ``state`` with its last reading and ignores
    ``command``, so the loop never raises; the loop reads ``fault`` at the start of every
    tick and turns it into its own fault state (``control/loop.py``).
    """

    @property
    def fault(self) -> str | None:
        """A sentence naming the robot's address and the reason, or None."""
        ...

    def recover(self) -> None:
        """The robot's own error recovery (libfranka's ``automaticErrorRecovery``)."""
        ...
