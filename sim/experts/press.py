"""Pressing on a surface through the teleoperation stack: a force estimate and a plan that
sinks into the surface as deep as the force asks.

The expert presses the way an operator does with force feedback: it feels the contact
force (the follower's ``tau_ext`` estimate turned into a force at the TCP, which is what
the FP loop plays back on GELLO) and pushes the hand further or less far until the force
is right. Nothing here reads MuJoCo's contacts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gelloforce.control.dynamics import PandaDynamics
from gelloforce.sim.experts.trajectory import LinePath, Pose

TCP_FRAME = "panda_hand_tcp"


def tcp_wrench(dynamics: PandaDynamics, q_rad: np.ndarray, tau_ext_nm: np.ndarray) -> np.ndarray:
    """(6,) force (N) and moment (N m) the TCP applies to the world, base-aligned axes,
    from the joint torques ``tau_ext`` (Franka's sign: tau_ext = J^T w on the world).

    Least squares through the TCP Jacobian: seven torques, six wrench components.
    """
    jac = dynamics.jacobian(np.asarray(q_rad, dtype=float), TCP_FRAME)
    wrench, *_ = np.linalg.lstsq(jac.T, np.asarray(tau_ext_nm, dtype=float), rcond=None)
    return np.asarray(wrench, dtype=float)


@dataclass
class Depth:
    """How far the plan goes past the surface along its inward normal (m; negative:
    above it). Shared by the press paths of a pass, so the force loop moves them all."""

    m: float = 0.0


@dataclass(frozen=True)
class PressPath:
    """A straight path on the surface, sunk ``depth.m`` along ``inward`` at every point."""

    line: LinePath
    inward: np.ndarray
    depth: Depth

    def at(self, u: float) -> Pose:
        return self.line.at(u).translated(self.depth.m * self.inward)


@dataclass(frozen=True)
class PressConfig:
    """The force loop (units in names)."""

    target_n: float = 8.0
    """Press force aimed at: well past the board's 3 N erasing threshold, with the force
    estimate's error (a few tenths of a newton after taring) far from mattering."""
    contact_n: float = 2.0
    """Estimated force at which the descent is judged to have met the surface."""
    descend_mps: float = 0.02
    """Speed of the plan's descent until contact."""
    gain_m_per_ns: float = 0.003
    """Integral gain: depth change per second per newton of force error."""
    max_rate_mps: float = 0.03
    depth_range_m: tuple[float, float] = (-0.05, 0.04)


class PressLoop:
    """Integral force control of :class:`Depth` from the estimated press force."""

    def __init__(self, config: PressConfig | None = None) -> None:
        self.config = config or PressConfig()
        self.depth = Depth()
        self.in_contact = False
        self.steady_s = 0.0
        """Time since the descent ended (contact met, or the hold depth reached)."""
        self.hold_depth_m: float | None = None

    def start(self, depth_m: float, hold_depth_m: float | None = None) -> None:
        """A new descent from ``depth_m``. With ``hold_depth_m`` the descent stops there
        whatever it feels (a pass that does not press: it looks the same until then)."""
        self.depth.m = depth_m
        self.in_contact = False
        self.steady_s = 0.0
        self.hold_depth_m = hold_depth_m

    def update(self, press_n: float, dt_s: float) -> None:
        """One control tick with the estimated press force."""
        cfg = self.config
        low, high = cfg.depth_range_m
        if self.hold_depth_m is not None:
            self.depth.m = min(self.depth.m + cfg.descend_mps * dt_s, self.hold_depth_m)
            if self.depth.m >= self.hold_depth_m:
                self.steady_s += dt_s
            return
        if not self.in_contact and press_n >= cfg.contact_n:
            self.in_contact = True
        if self.in_contact:
            self.steady_s += dt_s
            rate = cfg.gain_m_per_ns * (cfg.target_n - press_n)
            rate = min(max(rate, -cfg.max_rate_mps), cfg.max_rate_mps)
        else:
            rate = cfg.descend_mps
        self.depth.m = min(max(self.depth.m + rate * dt_s, low), high)
