"""GELLO leader calibration: joint IDs, signs, offsets and gripper range, in a TOML file.

GELLO's horns mount on the servo spline in quarter turns, so a joint's zero sits a whole
multiple of pi/2 away from the servo's zero. Holding the arm in a known pose and picking,
per joint, the multiple of pi/2 that brings the reading nearest that pose recovers it;
what is left over is the mechanical error of the pose, which must be small. A residual
above ``tolerance_rad`` means the arm was not in the pose (or a sign is wrong), so we
refuse and name the joint instead of writing a calibration that would fling the follower.

The file is TOML so a person can read and edit it (e.g. fine-tune one offset) by hand.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gelloforce.control.follower.panda_constants import HOME_Q_RAD

#: Franka's usual ready pose; GELLO's Franka build is calibrated in it.
PANDA_HOME_RAD: tuple[float, ...] = tuple(float(q) for q in HOME_Q_RAD)


@dataclass
class GelloCalibration:
    """Everything needed to turn raw servo readings into follower joint angles."""

    #: Servo IDs of the seven arm joints, base to wrist.
    joint_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    #: +1 or -1 per joint: whether the servo turns with the follower joint.
    joint_signs: tuple[int, ...] = (1, 1, 1, 1, 1, 1, 1)
    #: q = sign * theta_servo - offset  (rad), theta measured from the servo's zero count.
    joint_offsets_rad: tuple[float, ...] = (0.0,) * 7
    gripper_id: int = 8
    #: Servo angle (rad, from the servo's zero) with the trigger released / squeezed.
    gripper_open_rad: float = 0.0
    gripper_closed_rad: float = 0.8
    #: Optional per-joint torque constants (Nm/A) from a bench fit; None = model spec.
    torque_constants_nm_per_a: tuple[float, ...] | None = None
    #: Identified leader gravity parameters (28,): per link [m, m c_x, m c_y, m c_z] in kg
    #: and kg m (``gelloforce calibrate --dynamics``); None = the documented estimates.
    gravity_parameters: tuple[float, ...] | None = None
    #: Free text: which GELLO, when, by whom.
    notes: str = ""
    extra: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.joint_ids)
        if len(set(self.joint_ids)) != n or self.gripper_id in self.joint_ids:
            raise ValueError("joint and gripper IDs must be distinct")
        if len(self.joint_signs) != n or len(self.joint_offsets_rad) != n:
            raise ValueError(f"need {n} signs and {n} offsets, one per joint ID")
        if any(s not in (1, -1) for s in self.joint_signs):
            raise ValueError(f"joint signs must be +1 or -1, got {self.joint_signs}")
        if self.gripper_open_rad == self.gripper_closed_rad:
            raise ValueError("gripper open and closed angles must differ")
        if self.torque_constants_nm_per_a is not None and len(self.torque_constants_nm_per_a) != n:
            raise ValueError("torque_constants_nm_per_a needs one value per joint")
        if self.gravity_parameters is not None:
            params = np.asarray(self.gravity_parameters, dtype=float)
            if params.shape != (4 * n,) or not np.all(np.isfinite(params)):
                raise ValueError(f"gravity_parameters needs {4 * n} finite values")
            if np.any(params[::4] <= 0):
                raise ValueError("gravity_parameters: every link mass must be > 0")

    @property
    def all_ids(self) -> tuple[int, ...]:
        return (*self.joint_ids, self.gripper_id)

    def joint_angles(self, theta_rad: np.ndarray) -> np.ndarray:
        """Servo angles (7,) -> follower-frame joint angles (7,)."""
        return np.asarray(self.joint_signs) * theta_rad - np.asarray(self.joint_offsets_rad)

    def gripper_fraction(self, theta_rad: float) -> float:
        span = self.gripper_closed_rad - self.gripper_open_rad
        return float(np.clip((theta_rad - self.gripper_open_rad) / span, 0.0, 1.0))

    # -- file I/O --------------------------------------------------------------------
    def to_toml(self) -> str:
        def fmt(values: Sequence[float]) -> str:
            return (
                "["
                + ", ".join(f"{v:.6f}" if isinstance(v, float) else str(v) for v in values)
                + "]"
            )

        lines = [
            "# gelloforce GELLO calibration. q = sign * theta_servo - offset (radians).",
            "# Edit by hand if you must; `gelloforce calibrate` rewrites it.",
            f"notes = {self.notes!r}".replace("'", '"'),
            "",
            "[joints]",
            f"ids = {fmt(self.joint_ids)}",
            f"signs = {fmt(self.joint_signs)}",
            f"offsets_rad = {fmt([float(x) for x in self.joint_offsets_rad])}",
        ]
        if self.torque_constants_nm_per_a is not None:
            lines.append(
                f"torque_constants_nm_per_a = {fmt([float(x) for x in self.torque_constants_nm_per_a])}"
            )
        if self.gravity_parameters is not None:
            p = np.asarray(self.gravity_parameters, dtype=float).reshape(-1, 4)
            com = p[:, 1:] / p[:, :1]
            lines += [
                "",
                "# Leader masses and centres of mass (link frames), fitted by",
                "# `gelloforce calibrate --dynamics`; used by gravity compensation.",
                "[dynamics]",
                f"link_masses_kg = {fmt([float(m) for m in p[:, 0]])}",
                "link_com_m = [" + ", ".join(fmt([float(x) for x in c]) for c in com) + "]",
            ]
        lines += [
            "",
            "[gripper]",
            f"id = {self.gripper_id}",
            f"open_rad = {self.gripper_open_rad:.6f}",
            f"closed_rad = {self.gripper_closed_rad:.6f}",
            "",
        ]
        return "\n".join(lines)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(self.to_toml(), encoding="utf-8")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> GelloCalibration:
        """Read and schema-check a calibration file (``control/calibration_file.py``).

        Raises:
            FileNotFoundError: no such file.
            ValueError: not readable, not TOML, or a key that breaks the schema (named).
        """
        from gelloforce.control.calibration_file import parse_calibration

        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(
                f"calibration file {path} not found; run `gelloforce calibrate`"
            ) from None
        except (OSError, UnicodeDecodeError) as exc:  # a directory, no permission, binary
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ValueError(f"calibration file {path} cannot be read: {reason}") from None
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"calibration file {path} is not valid TOML: {exc}") from None
        return cls(**parse_calibration(doc, path))


class CalibrationError(ValueError):
    """The arm was not in the expected pose: names the joints that are off."""


@dataclass(frozen=True)
class CalibrationResult:
    offsets_rad: tuple[float, ...]
    residuals_rad: tuple[float, ...]


def solve_offsets(
    theta_rad: np.ndarray,
    signs: Sequence[int],
    known_pose_rad: Sequence[float],
    tolerance_rad: float = 0.3,
    fine: bool = False,
) -> CalibrationResult:
    """Per joint, the multiple of pi/2 that maps the reading nearest the known pose.

    Args:
        theta_rad: servo angles (from each servo's zero count) with the arm in the pose.
        signs: +1/-1 per joint.
        known_pose_rad: the follower joint angles of that pose.
        tolerance_rad: largest residual accepted; above it the pose is refused.
        fine: also absorb the residual into the offset (a bench jig that holds the pose
            exactly); by default only the quarter-turn part is stored, as GELLO does.
    """
    theta = np.asarray(theta_rad, dtype=float)
    sign = np.asarray(signs, dtype=float)
    q_known = np.asarray(known_pose_rad, dtype=float)
    # q = sign*theta - offset  =>  ideal offset = sign*theta - q_known; snap to pi/2.
    ideal = sign * theta - q_known
    quarter = math.pi / 2
    offsets = np.round(ideal / quarter) * quarter
    residuals = ideal - offsets
    off_joints = [
        f"joint {j + 1} is {abs(r):.2f} rad ({math.degrees(abs(r)):.0f} deg) from the expected pose"
        for j, r in enumerate(residuals)
        if abs(r) > tolerance_rad
    ]
    if off_joints:
        raise CalibrationError(
            "arm not in the calibration pose: "
            + "; ".join(off_joints)
            + f" (tolerance {tolerance_rad:.2f} rad). Move it into the pose, or check that joint's sign."
        )
    if fine:
        offsets = ideal
    return CalibrationResult(
        offsets_rad=tuple(float(x) for x in offsets),
        residuals_rad=tuple(float(x) for x in residuals),
    )


def detect_signs(
    theta_a_rad: np.ndarray,
    theta_b_rad: np.ndarray,
    pose_a_rad: Sequence[float],
    pose_b_rad: Sequence[float],
) -> tuple[int, ...]:
    """Signs from two known poses: each joint's servo must move with or against it.

    A joint that the two poses do not move (or that the servo did not see move) cannot be
    decided and is refused, naming the joint.
    """
    d_theta = np.asarray(theta_b_rad, float) - np.asarray(theta_a_rad, float)
    d_q = np.asarray(pose_b_rad, float) - np.asarray(pose_a_rad, float)
    undecided = [j + 1 for j in range(len(d_q)) if abs(d_q[j]) < 0.1 or abs(d_theta[j]) < 0.05]
    if undecided:
        raise CalibrationError(
            f"cannot detect the sign of joint(s) {undecided}: they did not move between the poses"
        )
    return tuple(int(np.sign(d_theta[j] * d_q[j])) for j in range(len(d_q)))
