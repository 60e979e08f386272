"""Identify the GELLO leader's mass parameters: hold poses, read currents, least squares.

At rest the motor torque that holds a pose is gravity, ``tau = Y(q) pi``, linear in the
link masses and first moments ``pi`` (``LeaderModel.gravity_regressor``). The servos hold
each pose in position mode and Present Current, through the torque constant, gives
``tau``. Friction makes the holding torque differ from gravity by about the sliding
friction, in the direction the joint last moved (it stops as soon as the servo's push no
longer beats friction). So every pose is approached twice, from above and from below, the
direction each joint last moved is recorded, and the fit has one friction column per
joint: ``tau_j = Y_j(q) pi + s_j F_j``. Averaging the two approaches alone is not enough:
moving the elbow changes the shoulder's gravity load, so the shoulder's last motion need
not follow its own goal.

Gravity does not see every parameter (joint 1 is vertical; a first moment along a joint
axis never makes torque about it). The fit is the minimum-norm change to the prior (the
documented estimate), so what the poses cannot see stays at the prior and what they can
see (the base parameters, :func:`base_parameters`) is fitted. Accuracy is that of the
torque constant: a k_t 10 % off scales every identified mass by 10 %.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from gelloforce.control.dynamixel.constants import OperatingMode
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.leader_model import N_LINKS, LeaderModel

if TYPE_CHECKING:
    from gelloforce.control.leader import GelloLeader

#: Largest holding torque a pose may need (Nm): XL330-M288 position mode, with margin.
MAX_HOLD_TORQUE_NM = 0.35


@dataclass(frozen=True)
class HoldSample:
    """One held pose: joint angles (7,) rad, holding torque (7,) Nm, last motion (7,) ±1/0."""

    q_rad: np.ndarray
    tau_nm: np.ndarray
    direction: np.ndarray


@dataclass(frozen=True)
class HoldSettings:
    """Timing of the procedure; the defaults suit an XL330 GELLO."""

    #: Each pose is approached from ``± approach_rad`` on every joint.
    approach_rad: float = 0.1
    move_s: float = 1.0
    #: After a move, wait until every joint reads slower than ``still_rad_s`` for
    #: ``still_s`` (the position servo rings on a light arm, damped only by friction),
    #: but at least ``min_settle_s`` and at most ``max_settle_s``.
    still_rad_s: float = 0.02
    still_s: float = 0.4
    min_settle_s: float = 2.0
    max_settle_s: float = 5.0
    average_s: float = 0.3
    #: Position D Gain while holding poses. The X-series default (0) leaves the position
    #: servo damped only by friction, so it rings and stops anywhere inside the friction
    #: band; damped, each approach ends on its own side of the band and the two cancel.
    #: About critical on the shoulder of an XL330 GELLO (2.85e-5 Nm s/rad per unit).
    position_d_gain: int = 7000
    #: Position P Gain while holding poses: three times the XL330 default (400), so that
    #: the arm sags about 0.07 rad under its weight instead of 0.2 (a sagging pose moves
    #: into a heavier one, which on the shoulder can run away onto the stop).
    position_p_gain: int = 1200
    #: A held pose further than this from its goal on any joint was not held (the servo
    #: could not carry the arm there, or it rests on a stop): it is left out of the fit.
    max_pose_error_rad: float = 0.2
    #: Host period while moving and sampling; also keeps the Bus Watchdog fed.
    period_s: float = 0.02


def identification_poses(
    model: LeaderModel,
    n: int = 12,
    seed: int = 0,
    margin_rad: float = 0.4,
    approach_rad: float = HoldSettings.approach_rad,
) -> list[np.ndarray]:
    """``n`` poses that excite the gravity regressor and that the servos can hold.

    Drawn uniformly inside the limits (``margin_rad`` off them, so the approach stays clear),
    kept if no joint needs more than :data:`MAX_HOLD_TORQUE_NM` there or at the approach
    points ``± approach_rad``, then chosen greedily to
    maximise the smallest singular value of the stacked regressor's base columns.
    """
    rng = np.random.default_rng(seed)
    lo, hi = model.lower_limit_rad + margin_rad, model.upper_limit_rad - margin_rad
    candidates: list[np.ndarray] = []
    while len(candidates) < 8 * n:
        q = rng.uniform(lo, hi)
        visited = (q, q + approach_rad, q - approach_rad)
        if max(np.abs(model.gravity(p)).max() for p in visited) < MAX_HOLD_TORQUE_NM:
            candidates.append(q)
    columns = _base_columns(model)
    chosen: list[np.ndarray] = []
    for _ in range(n):

        def score(q: np.ndarray) -> float:
            stack = np.vstack([model.gravity_regressor(p)[:, columns] for p in (*chosen, q)])
            return float(np.linalg.svd(stack, compute_uv=False)[-1])

        best = max(range(len(candidates)), key=lambda i: score(candidates[i]))
        chosen.append(candidates.pop(best))
    return chosen


def _random_regressor(model: LeaderModel, n: int = 200, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = rng.uniform(model.lower_limit_rad, model.upper_limit_rad, (n, N_LINKS))
    return np.vstack([model.gravity_regressor(q) for q in poses])


def _base_columns(model: LeaderModel) -> np.ndarray:
    """Indices of a maximal set of independent regressor columns (QR with pivoting)."""
    _, r, perm = scipy.linalg.qr(_random_regressor(model), mode="economic", pivoting=True)
    rank = int(np.sum(np.abs(np.diag(r)) > 1e-8 * abs(r[0, 0])))
    return np.sort(perm[:rank])


def base_parameters(model: LeaderModel, params: np.ndarray) -> np.ndarray:
    """The identifiable combinations of ``params`` (28,): ``beta = K pi``.

    From ``W P = Q [R1 R2]`` (QR with column pivoting of a rich random regressor), the
    base parameters are ``beta = pi_b + R1^-1 R2 pi_d``: two parameter vectors with the same
    ``beta`` give the same gravity torque in every pose.
    """
    _, r, perm = scipy.linalg.qr(_random_regressor(model), mode="economic", pivoting=True)
    rank = int(np.sum(np.abs(np.diag(r)) > 1e-8 * abs(r[0, 0])))
    permuted = np.asarray(params, dtype=float)[perm]
    r1, r2 = r[:rank, :rank], r[:rank, rank:]
    return permuted[:rank] + scipy.linalg.solve_triangular(r1, r2 @ permuted[rank:])


@dataclass(frozen=True)
class IdentificationResult:
    """What the fit found and how well it explains the measurements."""

    params: np.ndarray  # (28,) per link [m, m c_x, m c_y, m c_z]
    friction_nm: np.ndarray  # (7,) holding friction per joint (the sliding level)
    rank: int  # independent directions the poses excited
    residual_rms_nm: float  # measured minus fitted holding torque
    prior_residual_rms_nm: float  # the same for the prior model

    @property
    def link_masses_kg(self) -> np.ndarray:
        return self.params.reshape(N_LINKS, 4)[:, 0].copy()

    @property
    def link_com_m(self) -> np.ndarray:
        """(7, 3) centres of mass, each in its link's frame."""
        p = self.params.reshape(N_LINKS, 4)
        return p[:, 1:] / p[:, :1]


def fit_gravity_parameters(
    model: LeaderModel, samples: Sequence[HoldSample], prior: np.ndarray | None = None
) -> IdentificationResult:
    """Least squares on ``[Y | diag(s)]``: the minimum-norm change to ``prior``, and friction."""
    if len(samples) < 2:
        raise ValueError("need at least two held poses")
    prior = model.gravity_parameters if prior is None else np.asarray(prior, dtype=float)
    regressor = np.vstack(
        [np.hstack([model.gravity_regressor(s.q_rad), np.diag(s.direction)]) for s in samples]
    )
    tau = np.concatenate([s.tau_nm for s in samples])
    n_params = prior.size
    residual = tau - regressor[:, :n_params] @ prior
    solution, _, rank, _ = scipy.linalg.lstsq(regressor, residual, cond=1e-6)
    params = prior + solution[:n_params]
    fitted = residual - regressor @ solution
    return IdentificationResult(
        params=params,
        friction_nm=solution[n_params:],
        rank=int(rank),
        residual_rms_nm=float(np.sqrt(np.mean(fitted**2))),
        prior_residual_rms_nm=float(np.sqrt(np.mean(residual**2))),
    )


Wait = Callable[[float], None]


class PoseHolder:
    """Drives a connected :class:`~gelloforce.control.leader.GelloLeader` through poses.

    ``wait(seconds)`` lets time pass: ``time.sleep`` on a real GELLO, the virtual GELLO's
    ``step`` in a simulation. The joints run in position mode while it holds poses, and
    go back to current mode (zero current) on :meth:`close`. Extended position mode,
    because a joint's goal with GELLO's quarter-turn horn offsets can lie outside the
    single turn (0..4095) that plain position mode accepts, and a refused goal inside a
    SYNC_WRITE is silent.
    """

    def __init__(
        self, leader: GelloLeader, wait: Wait, settings: HoldSettings | None = None
    ) -> None:
        self.leader = leader
        self.wait = wait
        self.settings = settings or HoldSettings()
        self._joint_ids = list(leader.ids[: leader.dof])
        self._direction = np.zeros(leader.dof)
        leader.bus.set_torque(self._joint_ids, False)
        leader.bus.set_operating_mode(self._joint_ids, OperatingMode.EXTENDED_POSITION)
        self._gains = {
            reg: {i: leader.bus.read(i, reg) for i in self._joint_ids}
            for reg in (Reg.POSITION_P_GAIN, Reg.POSITION_D_GAIN)
        }
        for reg, gain in (
            (Reg.POSITION_P_GAIN, self.settings.position_p_gain),
            (Reg.POSITION_D_GAIN, self.settings.position_d_gain),
        ):
            leader.bus.sync_write(reg, {i: gain for i in self._joint_ids})
        q_now = leader.read().q_rad
        leader.bus.sync_write(Reg.GOAL_POSITION, leader.joint_goal_counts(q_now))
        leader.bus.set_torque(self._joint_ids, True)

    def _tick(self) -> np.ndarray:
        """Let one period pass; returns the joint speeds read after it.

        Also keeps, per joint, the sign of its last reading faster than ``still_rad_s``:
        the direction friction acts against once it stops.
        """
        self.wait(self.settings.period_s)
        dq = self.leader.read().dq_rad_s
        moving = np.abs(dq) >= self.settings.still_rad_s
        self._direction = np.where(moving, np.sign(dq), self._direction)
        return dq

    def move_to(self, q_goal_rad: np.ndarray) -> None:
        """Smoothstep from the present pose to ``q_goal_rad``, then settle."""
        s = self.settings
        start = self.leader.read().q_rad
        steps = max(1, int(round(s.move_s / s.period_s)))
        for k in range(1, steps + 1):
            x = k / steps
            blend = x * x * (3 - 2 * x)
            goal = start + blend * (np.asarray(q_goal_rad) - start)
            self.leader.bus.sync_write(Reg.GOAL_POSITION, self.leader.joint_goal_counts(goal))
            self._tick()
        still_ticks, elapsed = 0, 0.0
        while elapsed < s.max_settle_s:
            speed = np.abs(self._tick()).max()
            elapsed += s.period_s
            still_ticks = still_ticks + 1 if speed < s.still_rad_s else 0
            if elapsed >= s.min_settle_s and still_ticks * s.period_s >= s.still_s:
                return

    def sample(self) -> HoldSample:
        """Mean joint angles and holding torque over ``average_s``."""
        qs, taus = [], []
        for _ in range(max(1, int(round(self.settings.average_s / self.settings.period_s)))):
            self.wait(self.settings.period_s)
            state = self.leader.read()
            qs.append(state.q_rad)
            taus.append(self.leader.current_to_torque_nm(state.current_ma))
        return HoldSample(np.mean(qs, axis=0), np.mean(taus, axis=0), self._direction.copy())

    def hold(self, pose_rad: np.ndarray) -> list[HoldSample]:
        """The pose approached from above and from below: up to two samples.

        An approach that ends further than ``max_pose_error_rad`` from the pose on any
        joint is dropped: there the servos did not hold the arm, something else did.
        """
        out = []
        for side in (1.0, -1.0):
            self.move_to(pose_rad + side * self.settings.approach_rad)
            self.move_to(pose_rad)
            sample = self.sample()
            if np.abs(sample.q_rad - pose_rad).max() <= self.settings.max_pose_error_rad:
                out.append(sample)
        return out

    def close(self) -> None:
        """Back to current mode at zero current, with the servos' own position gains."""
        bus, ids = self.leader.bus, self._joint_ids
        bus.set_torque(ids, False)
        for reg, gains in self._gains.items():
            bus.sync_write(reg, gains)
        bus.set_operating_mode(ids, OperatingMode.CURRENT)
        bus.sync_write(Reg.GOAL_CURRENT, {i: 0 for i in ids})
        bus.set_torque(ids, True)


def identify_leader(
    leader: GelloLeader,
    wait: Wait,
    model: LeaderModel | None = None,
    poses: Sequence[np.ndarray] | None = None,
    settings: HoldSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> IdentificationResult:
    """Hold every pose (from both sides), then fit; the leader is left in current mode."""
    model = model or LeaderModel()
    poses = list(poses) if poses is not None else identification_poses(model)
    holder = PoseHolder(leader, wait, settings)
    samples: list[HoldSample] = []
    try:
        for i, pose in enumerate(poses):
            samples += holder.hold(np.asarray(pose, dtype=float))
            if progress is not None:
                progress(i + 1, len(poses))
    finally:
        holder.close()
    if len(samples) < len(poses):
        raise ValueError(
            f"only {len(samples)} of {2 * len(poses)} approaches held their pose; "
            "the servos cannot carry the arm in these poses (check power and current limit)"
        )
    return fit_gravity_parameters(model, samples)
