"""The paper's Fig. 2 scenario: the operator pushes the follower into a fixed block.

The simulated rig gets an immovable block just under the fingertips (2 cm below them in
the home pose). The virtual GELLO's hand then moves the leader along a fixed profile:
rest, press the fingertips 6 cm down (into the block) over one second, hold, and come
back up. The follower tracks the leader with its impedance controller, the block stops
it, the momentum observer estimates ``tau_ext`` and the feedback law turns it into
leader goal current. Under ``none`` the leader current stays zero all along; under
``fp`` it opposes the push on the loaded joints (the shoulder, joint 2, and the elbow,
joint 4) while the contact lasts.

Everything runs through the real parts: the Dynamixel SDK talking to the virtual GELLO,
the FP loop and MuJoCo. The loop is ticked as fast as the CPU allows (no real-time
sleeping), so the whole figure takes seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.feedback.registry import law_spec
from gelloforce.control.loop import LoopConfig

if TYPE_CHECKING:
    from gelloforce.sim.rig import SimRig

#: An immovable block whose top is 2 cm below the fingertips in the home pose.
BLOCK_POS_M = (0.31, 0.0, 1.165)
BLOCK_HALF_SIZE_M = (0.1, 0.1, 0.05)
#: Fingertip travel the hand asks for: 2 cm to reach the block, 4 cm into it.
PRESS_DEPTH_M = 0.06


@dataclass(frozen=True)
class ContactProfile:
    """When the hand presses (seconds from engage); the press and release are smooth ramps."""

    rest_s: float = 1.0
    press_s: float = 1.0
    hold_s: float = 2.0
    release_s: float = 1.0
    after_s: float = 1.0

    @property
    def duration_s(self) -> float:
        return self.rest_s + self.press_s + self.hold_s + self.release_s + self.after_s

    def depth_fraction(self, t_s: float) -> float:
        """0 at rest, 1 fully pressed; a cosine ramp in between (no step for the hand)."""
        t = t_s - self.rest_s
        if t <= 0.0:
            return 0.0
        if t < self.press_s:
            return 0.5 - 0.5 * np.cos(np.pi * t / self.press_s)
        t -= self.press_s
        if t < self.hold_s:
            return 1.0
        t -= self.hold_s
        if t < self.release_s:
            return 0.5 + 0.5 * np.cos(np.pi * t / self.release_s)
        return 0.0


@dataclass
class ContactTrace:
    """One controller's run of the scenario, one row per loop tick (arrays ``(T, 7)``)."""

    controller: str
    k_f: float
    t_s: np.ndarray
    depth_fraction: np.ndarray
    leader_goal_current_ma: np.ndarray
    """The goal current each tick wrote to the leader's servos (mA)."""
    tau_leader_nm: np.ndarray
    tau_ext_nm: np.ndarray
    tau_ext_true_nm: np.ndarray
    q_leader_rad: np.ndarray
    q_follower_rad: np.ndarray
    #: +1/-1 per joint: the servo's direction against the joint's (the GELLO build's),
    #: so ``leader_goal_current_ma`` has the sign of ``servo_signs * tau_leader_nm``.
    servo_signs: np.ndarray
    faults: list[str] = field(default_factory=list)


def _press_direction(rig: SimRig, home: np.ndarray) -> np.ndarray:
    """Joint-space step that moves the fingertips ``PRESS_DEPTH_M`` straight down."""
    jac = rig.follower.nominal_dynamics.jacobian(home)[:3]
    return np.linalg.pinv(jac) @ np.array([0.0, 0.0, -PRESS_DEPTH_M])


def run_contact_episodes(
    controllers: Sequence[str] = ("none", "fp"),
    *,
    k_f: float = LoopConfig.k_f,
    rate_hz: float = LoopConfig.rate_hz,
    profile: ContactProfile | None = None,
) -> list[ContactTrace]:
    """Run the scenario once per controller on one simulated rig (reset between runs)."""
    from gelloforce.control.calibration import PANDA_HOME_RAD
    from gelloforce.control.loop import TeleopLoop
    from gelloforce.sim.panda_scene import add_fixed_block
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    profile = profile or ContactProfile()
    home = np.asarray(PANDA_HOME_RAD, dtype=float)
    block = partial(add_fixed_block, pos=BLOCK_POS_M, size=BLOCK_HALF_SIZE_M)
    rig = build_sim_rig(SimRigConfig(task=None, scene_extras=(block,)))
    traces = []
    try:
        push = _press_direction(rig, home)
        for controller in controllers:
            rig.reset(0)
            loop = TeleopLoop.for_rig(
                rig, LoopConfig(controller=controller, k_f=k_f, rate_hz=rate_hz)
            )
            for _ in range(int(rate_hz // 2)):  # start-up: bias and deadband while disengaged
                loop.tick()
            loop.engage()
            for _ in range(int(rate_hz)):  # the engage ramp, hand at rest
                loop.tick()
            rows = []
            for k in range(int(round(profile.duration_s * rate_hz))):
                t = k / rate_hz
                depth = profile.depth_fraction(t)
                rig.set_hand_target(home + depth * push, 0.0)
                rows.append((t, depth, loop.tick()))
            samples = [s for _, _, s in rows]
            traces.append(
                ContactTrace(
                    controller=controller,
                    k_f=k_f if law_spec(controller).has_gain else 0.0,
                    t_s=np.array([t for t, _, _ in rows]),
                    depth_fraction=np.array([d for _, d, _ in rows]),
                    leader_goal_current_ma=np.array(
                        [s.leader_goal_current_ma[:7] for s in samples]
                    ),
                    tau_leader_nm=np.array([s.tau_leader[:7] for s in samples]),
                    tau_ext_nm=np.array([s.tau_ext[:7] for s in samples]),
                    tau_ext_true_nm=np.array(
                        [
                            s.tau_ext_true[:7] if s.tau_ext_true is not None else np.full(7, np.nan)
                            for s in samples
                        ]
                    ),
                    q_leader_rad=np.array([s.q_leader[:7] for s in samples]),
                    q_follower_rad=np.array([s.q_follower[:7] for s in samples]),
                    servo_signs=np.asarray(rig.leader.calibration.joint_signs[:7], dtype=float),
                    faults=sorted({s.fault for s in samples if s.fault}),
                )
            )
    finally:
        rig.close()
    return traces
