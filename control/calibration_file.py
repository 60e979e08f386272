"""Schema of the calibration TOML: types, lengths, finiteness and ranges, refused by key name.

The file is meant to be edited by hand, so it is checked like user input. Before this,
``joints = 5`` or ``signs = [[1], ...]`` crashed with a traceback, and
``offsets_rad = [nan, ...]``, ``[inf, ...]`` or ``closed_rad = nan`` were accepted and
would have turned every servo reading into NaN joint targets for the follower. Each
problem is reported as ``calibration file gello.toml: joints.signs[2] must be +1 or -1,
got 0`` — the dotted key, the index, the rule and the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TypedDict, TypeGuard

#: Largest |angle| accepted for offsets and gripper angles: two servo turns.
MAX_ANGLE_RAD = 4 * math.pi
#: Dynamixel IDs are 0..252 (253 is reserved, 254 is broadcast).
MAX_SERVO_ID = 252
#: Upper bound of a plausible torque constant (XM430: about 1.8 Nm/A).
MAX_TORQUE_CONSTANT_NM_PER_A = 20.0

_JOINT_KEYS = {"ids", "signs", "offsets_rad", "torque_constants_nm_per_a"}
_GRIPPER_KEYS = {"id", "open_rad", "closed_rad"}
_DYNAMICS_KEYS = {"link_masses_kg", "link_com_m"}
_TOP_KEYS = {"notes", "joints", "gripper", "dynamics"}
#: Plausible bounds for a leader link: a printed part with a servo or two (kg), and how far
#: its centre of mass may sit from the link frame (m).
MAX_LINK_MASS_KG = 5.0
MAX_LINK_COM_M = 1.0


class CalibrationFileError(ValueError):
    """A calibration file that does not fit the schema; the message names the key."""


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool)


class CalibrationFields(TypedDict):
    """``GelloCalibration``'s keyword arguments, as the file gives them."""

    gravity_parameters: tuple[float, ...] | None
    joint_ids: tuple[int, ...]
    joint_signs: tuple[int, ...]
    joint_offsets_rad: tuple[float, ...]
    gripper_id: int
    gripper_open_rad: float
    gripper_closed_rad: float
    torque_constants_nm_per_a: tuple[float, ...] | None
    notes: str


class _Checker:
    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, message: str) -> CalibrationFileError:
        return CalibrationFileError(f"calibration file {self.path}: {key} {message}")

    def missing(self, key: str) -> CalibrationFileError:
        return CalibrationFileError(f"calibration file {self.path} lacks the key {key!r}")

    def table(self, doc: Mapping[str, object], key: str, allowed: set[str]) -> dict[str, object]:
        if key not in doc:
            raise self.missing(key)
        value = doc[key]
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a table ([{key}]), got {type(value).__name__}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}", f"is not a known key; known: {sorted(allowed)}")
        return value

    def angle(self, key: str, value: object) -> float:
        if not _is_number(value):
            raise self.fail(key, f"must be a number (radians), got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise self.fail(key, f"must be finite, got {value!r}")
        if abs(number) > MAX_ANGLE_RAD:
            raise self.fail(key, f"must be within ±{MAX_ANGLE_RAD:.2f} rad, got {number}")
        return number

    def servo_id(self, key: str, value: object) -> int:
        if not _is_int(value) or not 0 <= value <= MAX_SERVO_ID:
            raise self.fail(key, f"must be a servo ID, an integer 0..{MAX_SERVO_ID}, got {value!r}")
        return int(value)

    def array(
        self, table: Mapping[str, object], key: str, name: str, length: int | None
    ) -> list[object]:
        if key not in table:
            raise self.missing(name)
        value = table[key]
        if not isinstance(value, list):
            raise self.fail(name, f"must be an array, got {value!r}")
        if length is not None and len(value) != length:
            raise self.fail(
                name, f"must have {length} entries (one per joint ID), got {len(value)}"
            )
        return value


def parse_calibration(doc: Mapping[str, object], path: Path) -> CalibrationFields:
    """Check a parsed TOML document; return ``GelloCalibration`` keyword arguments."""
    check = _Checker(path)
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise check.fail(unknown[0], f"is not a known key; known: {sorted(_TOP_KEYS)}")
    notes = doc.get("notes", "")
    if not isinstance(notes, str):
        raise check.fail("notes", f"must be a string, got {notes!r}")
    joints = check.table(doc, "joints", _JOINT_KEYS)
    gripper = check.table(doc, "gripper", _GRIPPER_KEYS)

    raw_ids = check.array(joints, "ids", "joints.ids", None)
    if not 1 <= len(raw_ids) <= 16:
        raise check.fail("joints.ids", f"must list 1..16 servo IDs, got {len(raw_ids)}")
    ids = [check.servo_id(f"joints.ids[{i}]", v) for i, v in enumerate(raw_ids)]
    if len(set(ids)) != len(ids):
        raise check.fail("joints.ids", f"must be distinct, got {ids}")
    n = len(ids)
    signs = []
    for i, v in enumerate(check.array(joints, "signs", "joints.signs", n)):
        if not _is_int(v) or v not in (1, -1):
            raise check.fail(f"joints.signs[{i}]", f"must be +1 or -1, got {v!r}")
        signs.append(int(v))
    offsets = [
        check.angle(f"joints.offsets_rad[{i}]", v)
        for i, v in enumerate(check.array(joints, "offsets_rad", "joints.offsets_rad", n))
    ]
    torque_constants = None
    if "torque_constants_nm_per_a" in joints:
        torque_constants = []
        name = "joints.torque_constants_nm_per_a"
        for i, v in enumerate(check.array(joints, "torque_constants_nm_per_a", name, n)):
            if not _is_number(v) or not 0 < float(v) <= MAX_TORQUE_CONSTANT_NM_PER_A:
                raise check.fail(
                    f"{name}[{i}]",
                    f"must be a number in (0, {MAX_TORQUE_CONSTANT_NM_PER_A}] Nm/A, got {v!r}",
                )
            torque_constants.append(float(v))

    for key in sorted(_GRIPPER_KEYS):
        if key not in gripper:
            raise check.missing(f"gripper.{key}")
    gripper_id = check.servo_id("gripper.id", gripper["id"])
    if gripper_id in ids:
        raise check.fail("gripper.id", f"must differ from the joint IDs {ids}, got {gripper_id}")
    open_rad = check.angle("gripper.open_rad", gripper["open_rad"])
    closed_rad = check.angle("gripper.closed_rad", gripper["closed_rad"])
    if open_rad == closed_rad:
        raise check.fail("gripper.closed_rad", f"must differ from gripper.open_rad ({open_rad})")
    gravity_parameters = None
    if "dynamics" in doc:
        gravity_parameters = _parse_dynamics(check, check.table(doc, "dynamics", _DYNAMICS_KEYS), n)
    return {
        "gravity_parameters": gravity_parameters,
        "joint_ids": tuple(ids),
        "joint_signs": tuple(signs),
        "joint_offsets_rad": tuple(offsets),
        "gripper_id": gripper_id,
        "gripper_open_rad": open_rad,
        "gripper_closed_rad": closed_rad,
        "torque_constants_nm_per_a": tuple(torque_constants) if torque_constants else None,
        "notes": notes,
    }


def _parse_dynamics(check: _Checker, table: Mapping[str, object], n: int) -> tuple[float, ...]:
    """``[dynamics]`` -> gravity parameters, per link ``[m, m c_x, m c_y, m c_z]``."""
    masses = []
    for i, v in enumerate(check.array(table, "link_masses_kg", "dynamics.link_masses_kg", n)):
        if not _is_number(v) or not 0 < float(v) <= MAX_LINK_MASS_KG:
            raise check.fail(
                f"dynamics.link_masses_kg[{i}]", f"must be in (0, {MAX_LINK_MASS_KG}] kg, got {v!r}"
            )
        masses.append(float(v))
    params: list[float] = []
    for i, c in enumerate(check.array(table, "link_com_m", "dynamics.link_com_m", n)):
        key = f"dynamics.link_com_m[{i}]"
        if not isinstance(c, list) or len(c) != 3:
            raise check.fail(key, f"must be [x, y, z] in metres, got {c!r}")
        for v in c:
            if not _is_number(v) or not math.isfinite(float(v)) or abs(v) > MAX_LINK_COM_M:
                raise check.fail(key, f"must hold finite numbers within ±{MAX_LINK_COM_M} m")
        params += [masses[i], *(masses[i] * float(v) for v in c)]
    return tuple(params)
