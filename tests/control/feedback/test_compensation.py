"""Issue 17 on the whole rig: a virtual GELLO with gravity and stiction, through SDK and loop.

The virtual GELLO here has the rigid-body arm (``SimRigConfig(leader_dynamics=...)``); the
loop's compensation uses the control-side model of the same build. Each test lets the
simulated hand do what a person would: let go, push a joint slowly, push it to its stop.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from gelloforce.control.feedback.compensation import CompensationConfig
from gelloforce.control.leader_model import LeaderModel
from gelloforce.control.loop import LoopConfig, TeleopLoop
from gelloforce.sim.operator_hand import OperatorHand
from tests.control.conftest import BLOCK, HOME, press_target

RATE_HZ = 50.0
#: Poses the drift test releases the leader in: drawn once, well inside the limits (off
#: the barriers' band) and where the servos can hold the arm (|g| below 70 % of the limit).
N_POSES = 10


@pytest.fixture(scope="module")
def gravity_rig():
    from gelloforce.sim.leader_dynamics import LeaderDynamicsConfig
    from gelloforce.sim.panda_scene import add_fixed_block
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(
        SimRigConfig(
            task=None,
            scene_extras=(partial(add_fixed_block, **BLOCK),),
            leader_dynamics=LeaderDynamicsConfig(),
        )
    )
    yield rig
    rig.close()


@pytest.fixture
def rig(gravity_rig):
    gravity_rig.reset(0)
    gravity_rig.gello.hand.enabled = True
    return gravity_rig


def release_poses(saturation_nm: np.ndarray, n: int = N_POSES, seed: int = 17) -> list[np.ndarray]:
    """``n`` random poses off the barriers' band where gravity needs at most 70 % of what
    the leader may command (``saturation_nm``): elsewhere no compensation can hold it."""
    model = LeaderModel()
    lo, hi = model.lower_limit_rad + 0.3, model.upper_limit_rad - 0.3
    rng = np.random.default_rng(seed)
    poses: list[np.ndarray] = []
    while len(poses) < n:
        q = rng.uniform(lo, hi)
        if np.all(np.abs(model.gravity(q)) < 0.7 * saturation_nm):
            poses.append(q)
    return poses


def place(rig, q: np.ndarray) -> None:
    """The person puts the leader in pose ``q`` and holds it there."""
    rig.gello.physics.q_rad[:7] = q
    rig.gello.physics.dq_rad_s[:] = 0.0
    rig.gello.hand.set_target(q, 0.0)
    rig.gello.hand.enabled = True


def make_loop(rig, compensation: bool, rate_hz: float = RATE_HZ, **terms) -> TeleopLoop:
    config = LoopConfig(
        rate_hz=rate_hz,
        compensation=compensation,
        compensation_terms=CompensationConfig(**terms),
    )
    loop = TeleopLoop.for_rig(rig, config)
    for _ in range(int(rate_hz // 2)):  # start-up, disengaged: bias calibration
        loop.tick()
    return loop


def drift_after_release(rig, loop: TeleopLoop, q: np.ndarray, seconds: float = 1.0) -> float:
    """Furthest any joint gets (rad) from where the hand let go, over ``seconds``."""
    place(rig, q)
    for _ in range(int(RATE_HZ)):  # held still for 1 s, as a person would before letting go
        loop.tick()
    start = rig.gello.true_joint_positions()
    rig.gello.hand.enabled = False
    drift = 0.0
    for _ in range(int(seconds * RATE_HZ)):
        loop.tick()
        drift = max(drift, float(np.abs(rig.gello.true_joint_positions() - start).max()))
    return drift


def test_released_leader_sags_without_compensation_and_stays_with_it(rig, capsys):
    poses = release_poses(rig.leader.max_torque_nm())
    without = make_loop(rig, compensation=False)
    drift_off = [drift_after_release(rig, without, q) for q in poses]
    with_comp = make_loop(rig, compensation=True)
    drift_on = [drift_after_release(rig, with_comp, q) for q in poses]
    with capsys.disabled():
        print(
            "\n  drift in 1 s after release (rad, worst joint), 10 poses:"
            f"\n    uncompensated {np.round(drift_off, 3).tolist()}"
            f"\n    compensated   {np.round(drift_on, 4).tolist()}"
        )
    assert min(drift_off) > 0.1  # every pose sags visibly
    assert max(drift_on) < 0.02  # the bound


def breakaway_torque(
    rig, loop: TeleopLoop, joint: int, rate_nm_s: float = 0.02, moved_rad: float = 0.01
) -> float:
    """Largest hand torque on ``joint`` (Nm) before it has moved ``moved_rad``.

    The hand's target creeps away from the pose so that its push on the joint ramps up at
    about ``rate_nm_s``, the way a person starts a joint gently.
    """
    place(rig, HOME)
    for _ in range(int(RATE_HZ // 2)):
        loop.tick()
    hand = rig.gello.hand
    start = rig.gello.true_joint_positions()[joint]
    k = np.broadcast_to(np.asarray(hand.config.stiffness_nm_per_rad, float), (8,))[joint]
    target, peak = HOME.copy(), 0.0
    for tick in range(int(4 * RATE_HZ)):
        target[joint] = HOME[joint] + rate_nm_s * tick / RATE_HZ / k
        hand.set_target(target, 0.0)
        loop.tick()
        if abs(rig.gello.true_joint_positions()[joint] - start) > moved_rad:
            return peak
        peak = max(peak, float(abs(hand.applied_torque_nm[joint])))
    raise AssertionError(f"joint {joint + 1} never started to move")


def test_friction_compensation_lowers_the_force_to_start_moving(rig, capsys):
    # A light hand, so the ramp (not the hand's own damping) sets the torque.
    firm = rig.gello.hand
    rig.gello.hand = OperatorHand(
        replace(firm.config, stiffness_nm_per_rad=1.0, damping_nms_per_rad=0.01), HOME
    )
    try:
        plain = make_loop(rig, compensation=True, friction_scale=0.0)
        dither = make_loop(rig, compensation=True, friction_scale=0.8)
        off = [breakaway_torque(rig, plain, j) for j in range(7)]
        on = [breakaway_torque(rig, dither, j) for j in range(7)]
    finally:
        rig.gello.hand = firm
    with capsys.disabled():
        print(
            "\n  hand torque to start each joint (Nm):"
            f"\n    gravity only    {np.round(off, 4).tolist()}"
            f"\n    + friction comp {np.round(on, 4).tolist()}"
        )
    for j in range(7):
        assert on[j] < 0.6 * off[j], f"joint {j + 1}: {on[j]:.4f} vs {off[j]:.4f} Nm"


def distance_to_limit_when_pushed(
    rig, loop: TeleopLoop, joint: int, upper: bool, speed_rad_s: float = 0.5
) -> float:
    """Closest a joint gets to its limit (rad) when the hand pushes it past, then holds.

    The joint starts 0.3 rad inside its limit (the others at home); the hand's target moves
    at a person's ``speed_rad_s`` to 0.3 rad past the limit and stays there for 0.5 s.
    """
    rate_hz = loop.config.rate_hz
    model = LeaderModel()
    limit = (model.upper_limit_rad if upper else model.lower_limit_rad)[joint]
    direction = 1.0 if upper else -1.0
    start = HOME.copy()
    start[joint] = limit - direction * 0.3
    place(rig, start)
    for _ in range(int(rate_hz // 4)):
        loop.tick()
    target, closest = start.copy(), np.inf
    for tick in range(int((0.6 / speed_rad_s + 0.5) * rate_hz)):
        target[joint] = start[joint] + direction * min(speed_rad_s * tick / rate_hz, 0.6)
        rig.gello.hand.set_target(target, 0.0)
        loop.tick()
        q = rig.gello.true_joint_positions()[joint]
        closest = min(closest, direction * (limit - q))
    return float(closest)


#: Barriers are springs sampled by the loop; on the light wrist joints one stiff enough to
#: stop a push is stable only above about 150 Hz (compensation.sampled_gain_limits).
BARRIER_RATE_HZ = 200.0


def test_joint_limit_barriers_keep_every_joint_off_its_limit(rig, capsys):
    # A gentle push (0.15 Nm at most per joint): a person can always overpower an XL330.
    firm = rig.gello.hand
    rig.gello.hand = OperatorHand(replace(firm.config, torque_limit_nm=0.15), HOME)
    try:
        bare = make_loop(rig, True, BARRIER_RATE_HZ, limit_scale=0.0)
        barrier = make_loop(rig, True, BARRIER_RATE_HZ)
        sides = [(j, upper) for j in range(7) for upper in (False, True)]
        off = [distance_to_limit_when_pushed(rig, bare, j, up) for j, up in sides]
        on = [distance_to_limit_when_pushed(rig, barrier, j, up) for j, up in sides]
    finally:
        rig.gello.hand = firm
    with capsys.disabled():
        print(
            "\n  closest approach to each limit when pushed (rad; lower, upper per joint):"
            f"\n    no barrier {np.round(off, 3).tolist()}"
            f"\n    barrier    {np.round(on, 3).tolist()}"
        )
    assert max(off) < 0.01  # without barriers the hand drives each joint into its stop
    assert min(on) > 0.05, dict(zip(sides, np.round(on, 3), strict=True))


def _press_compensated(rig, controller: str):
    """tests/control/test_teleop_contact.py's press, with compensation on."""
    loop = TeleopLoop.for_rig(
        rig, LoopConfig(controller=controller, k_f=0.015, rate_hz=RATE_HZ, compensation=True)
    )
    n = int(RATE_HZ)
    for _ in range(n // 2):
        loop.tick()
    loop.engage()
    for _ in range(n):
        loop.tick()
    rig.set_hand_target(press_target(rig), 0.0)
    return [loop.tick() for _ in range(3 * n)]


def test_fp_contact_still_reaches_the_hand_with_compensation_on(rig):
    _press_compensated(rig, "none")
    hand_error_none = np.linalg.norm(rig.gello.hand.position_error_rad[:7])
    rig.reset(0)
    fp = _press_compensated(rig, "fp")
    hand_error_fp = np.linalg.norm(rig.gello.hand.position_error_rad[:7])
    feedback = np.array([s.tau_leader - s.tau_compensation for s in fp[-25:]]).mean(axis=0)
    tau_ext = np.array([s.tau_ext for s in fp[-25:]]).mean(axis=0)
    # The feedback part still opposes the push and is -k_f tau_ext in sign...
    assert feedback @ (press_target(rig) - HOME) < 0
    for j in (1, 3):
        assert np.sign(feedback[j]) == -np.sign(tau_ext[j])
    # ...so the hand still cannot reach its target, as it can with no feedback.
    assert hand_error_fp > 5 * max(hand_error_none, 1e-3)
    assert all(s.fault is None and s.tau_compensation is not None for s in fp)
