"""The GELLO leader's rigid-body model: the Panda's kinematics at GELLO's size, printed links.

GELLO's Franka build copies the Panda's joint axes with every link length scaled by
:data:`GELLO_LENGTH_SCALE`, so the leader's URDF is written here, in code, from the Panda
URDF that example-robot-data installs: the same joint origins (translations scaled), axes
and limits, and new inertials. Nothing is downloaded and no file is needed at run time.

Inertial estimates (:class:`LeaderInertialEstimate`), each link = printed part + servo:

- **Printed part:** the Panda link's shape at GELLO's size: its centre of mass scaled by
  ``s``, its rotational inertia that of the Panda link scaled to the printed mass and
  size (``m_print / m_panda * s^2 * I_panda``). The masses are estimates for PLA at two
  perimeters and 15 % infill on GELLO's thin-walled links (10-25 g), not measurements:
  ``gelloforce calibrate --dynamics`` identifies the real ones.
- **Servo:** link ``i`` carries the XL330 of joint ``i + 1`` at that joint's origin (the
  servo body is fixed to the proximal link, its horn drives the distal one): 18 g, a
  20 x 34 x 26 mm box (ROBOTIS e-manual).
- **Handle:** link 7 also carries the handle (20 g) and the trigger's XL330-M077 (18 g).
- **Armature:** the XL330-M288's rotor seen through its 288:1 gearbox, about 2e-4 kg m^2
  (rotor about 2e-9 kg m^2 x 288^2); it dominates the distal joints' inertia.

Gravity is the only term the compensation needs; the same model, with its armature, gives
the virtual GELLO its coupled dynamics (``sim/leader_dynamics.py``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from gelloforce.control.dynamics import panda_urdf_path
from gelloforce.control.rig import GELLO_LENGTH_SCALE

N_LINKS = 7
#: Gravity parameters per link: mass (kg) and first moment m*c (kg m) in the link frame.
PARAMS_PER_LINK = 4
HANDLE_FRAME = "gello_handle"
_JOINTS = tuple(f"panda_joint{i}" for i in range(1, N_LINKS + 1))


@dataclass(frozen=True)
class LeaderInertialEstimate:
    """Masses of a GELLO leader; the defaults are the documented estimates (module doc)."""

    #: Printed part of links 1..7 (kg).
    printed_link_mass_kg: tuple[float, ...] = (0.020, 0.015, 0.025, 0.025, 0.020, 0.012, 0.010)
    #: One XL330 (kg); links 1..6 carry one each at their distal joint.
    servo_mass_kg: float = 0.018
    servo_box_m: tuple[float, float, float] = (0.020, 0.034, 0.026)
    #: Handle on link 7 and its centre past the flange along joint 7's axis (kg, m).
    handle_mass_kg: float = 0.020
    handle_offset_m: float = 0.02
    #: Trigger servo on the handle (kg) and where it sits past the flange (x, z in m).
    trigger_servo_mass_kg: float = 0.018
    trigger_servo_offset_m: tuple[float, float] = (0.025, 0.03)
    #: Reflected rotor inertia per joint (kg m^2).
    armature_kg_m2: tuple[float, ...] = (2e-4,) * N_LINKS
    length_scale: float = GELLO_LENGTH_SCALE

    def __post_init__(self) -> None:
        if len(self.printed_link_mass_kg) != N_LINKS or len(self.armature_kg_m2) != N_LINKS:
            raise ValueError(f"printed_link_mass_kg and armature_kg_m2 need {N_LINKS} entries")
        masses = (*self.printed_link_mass_kg, self.servo_mass_kg, self.handle_mass_kg)
        if any(not np.isfinite(m) or m <= 0 for m in masses):
            raise ValueError("every mass must be finite and > 0")
        if self.trigger_servo_mass_kg < 0 or any(a < 0 for a in self.armature_kg_m2):
            raise ValueError("trigger_servo_mass_kg and armature_kg_m2 must be >= 0")
        if not 0 < self.length_scale <= 2:
            raise ValueError(f"length_scale must be in (0, 2], got {self.length_scale}")

    def scaled(
        self, link_factors: tuple[float, ...], handle_factor: float = 1.0
    ) -> LeaderInertialEstimate:
        """The same build with each printed link's mass (and the handle's) multiplied."""
        return replace(
            self,
            printed_link_mass_kg=tuple(
                m * f for m, f in zip(self.printed_link_mass_kg, link_factors, strict=True)
            ),
            handle_mass_kg=self.handle_mass_kg * handle_factor,
        )


def _vec(text: str | None) -> np.ndarray:
    return np.array([float(x) for x in (text or "0 0 0").split()])


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.9g}" for v in values)


class _Inertia(Protocol):
    """What ``_inertia_xml`` reads of a ``pinocchio.Inertia`` (pinocchio ships no stubs)."""

    @property
    def lever(self) -> np.ndarray: ...
    @property
    def mass(self) -> float: ...
    @property
    def inertia(self) -> np.ndarray: ...


def _inertia_xml(parent: ET.Element, inertia: _Inertia) -> None:
    """``<inertial>`` of a ``pinocchio.Inertia``."""
    node = ET.SubElement(parent, "inertial")
    ET.SubElement(node, "origin", xyz=_fmt(inertia.lever), rpy="0 0 0")
    ET.SubElement(node, "mass", value=f"{inertia.mass:.9g}")
    i = inertia.inertia
    ET.SubElement(
        node,
        "inertia",
        ixx=f"{i[0, 0]:.9g}",
        ixy=f"{i[0, 1]:.9g}",
        ixz=f"{i[0, 2]:.9g}",
        iyy=f"{i[1, 1]:.9g}",
        iyz=f"{i[1, 2]:.9g}",
        izz=f"{i[2, 2]:.9g}",
    )


def _child(node: ET.Element, tag: str) -> ET.Element:
    """``node``'s ``<tag>``; the Panda URDF has every one this module reads."""
    found = node.find(tag)
    if found is None:
        raise ValueError(f"Panda URDF: <{node.tag} name={node.get('name')!r}> has no <{tag}>")
    return found


def _attr(node: ET.Element, name: str) -> str:
    value = node.get(name)
    if value is None:
        raise ValueError(f"Panda URDF: <{node.tag}> has no {name}=")
    return value


def _panda_link_inertia(link: ET.Element) -> tuple[float, np.ndarray, np.ndarray]:
    """The Panda link's mass (kg), centre of mass (m, link frame) and inertia (kg m^2)."""
    inertial = _child(link, "inertial")
    origin = inertial.find("origin")
    com = _vec(origin.get("xyz") if origin is not None else None)
    mass = float(_attr(_child(inertial, "mass"), "value"))
    t = _child(inertial, "inertia").attrib
    tensor = np.array(
        [
            [float(t["ixx"]), float(t["ixy"]), float(t["ixz"])],
            [float(t["ixy"]), float(t["iyy"]), float(t["iyz"])],
            [float(t["ixz"]), float(t["iyz"]), float(t["izz"])],
        ]
    )
    return mass, com, tensor


def leader_urdf(estimate: LeaderInertialEstimate | None = None) -> str:
    """The leader's URDF text: Panda joints scaled by ``length_scale``, GELLO inertials."""
    import pinocchio as pin

    est = estimate or LeaderInertialEstimate()
    s = est.length_scale
    panda = ET.parse(panda_urdf_path()).getroot()
    links = {link.get("name"): link for link in panda.iter("link")}
    joints = {joint.get("name"): joint for joint in panda.iter("joint")}
    robot = ET.Element("robot", name="gello_panda")
    ET.SubElement(robot, "link", name="gello_link0")
    for i, name in enumerate(_JOINTS):
        panda_joint = joints[name]
        origin = _child(panda_joint, "origin")
        joint = ET.SubElement(robot, "joint", name=f"gello_joint{i + 1}", type="revolute")
        ET.SubElement(
            joint, "origin", xyz=_fmt(s * _vec(origin.get("xyz"))), rpy=origin.get("rpy", "0 0 0")
        )
        ET.SubElement(joint, "parent", link=f"gello_link{i}")
        ET.SubElement(joint, "child", link=f"gello_link{i + 1}")
        ET.SubElement(joint, "axis", xyz=_attr(_child(panda_joint, "axis"), "xyz"))
        limit = _child(panda_joint, "limit")
        ET.SubElement(
            joint,
            "limit",
            lower=_attr(limit, "lower"),
            upper=_attr(limit, "upper"),
            effort="0.5",
            velocity="6.0",
        )
        # Printed part: the Panda link's shape at GELLO's size and printed mass.
        m_panda, com, tensor = _panda_link_inertia(links[f"panda_link{i + 1}"])
        m_print = est.printed_link_mass_kg[i]
        body = pin.Inertia(m_print, s * com, (m_print / m_panda) * s**2 * tensor)
        # The servo of the next joint (or, on link 7, the handle and the trigger servo).
        next_name = _JOINTS[i + 1] if i + 1 < N_LINKS else "panda_joint8"
        at_next = s * _vec(_child(joints[next_name], "origin").get("xyz"))
        servo_box = pin.Inertia.FromBox(est.servo_mass_kg, *est.servo_box_m)
        if i + 1 < N_LINKS:
            body += pin.SE3(np.eye(3), at_next).act(servo_box)
        else:
            handle = pin.Inertia.FromBox(est.handle_mass_kg, 0.03, 0.03, 0.08)
            body += pin.SE3(np.eye(3), at_next + [0, 0, est.handle_offset_m]).act(handle)
            if est.trigger_servo_mass_kg > 0:
                trigger = pin.Inertia.FromBox(est.trigger_servo_mass_kg, *est.servo_box_m)
                dx, dz = est.trigger_servo_offset_m
                body += pin.SE3(np.eye(3), at_next + [dx, 0, dz]).act(trigger)
        link = ET.SubElement(robot, "link", name=f"gello_link{i + 1}")
        _inertia_xml(link, body)
    flange = ET.SubElement(robot, "joint", name="gello_handle_joint", type="fixed")
    ET.SubElement(
        flange, "origin", xyz=_fmt(s * _vec(_child(joints["panda_joint8"], "origin").get("xyz")))
    )
    ET.SubElement(flange, "parent", link=f"gello_link{N_LINKS}")
    ET.SubElement(flange, "child", link=HANDLE_FRAME)
    ET.SubElement(robot, "link", name=HANDLE_FRAME)
    return ET.tostring(robot, encoding="unicode")


class LeaderModel:
    """The leader on Pinocchio: gravity, its regressor, the handle's Jacobian.

    ``gravity_parameters`` (28,) are per link ``[m, m c_x, m c_y, m c_z]`` (kg, kg m, link
    frame): exactly what gravity depends on, and what identification fits.
    """

    def __init__(self, estimate: LeaderInertialEstimate | None = None) -> None:
        import pinocchio as pin

        self._pin = pin
        self.estimate = estimate or LeaderInertialEstimate()
        self.urdf = leader_urdf(self.estimate)
        self.model = pin.buildModelFromXML(self.urdf)
        if self.model.nq != N_LINKS:
            raise RuntimeError(f"leader URDF has {self.model.nq} joints, expected {N_LINKS}")
        self.model.armature[:] = np.asarray(self.estimate.armature_kg_m2, dtype=float)
        self.data = self.model.createData()
        self._handle_id = int(self.model.getFrameId(HANDLE_FRAME))
        self._zeros = np.zeros(N_LINKS)

    @property
    def lower_limit_rad(self) -> np.ndarray:
        return self.model.lowerPositionLimit.copy()

    @property
    def upper_limit_rad(self) -> np.ndarray:
        return self.model.upperPositionLimit.copy()

    @property
    def total_mass_kg(self) -> float:
        return float(sum(self.model.inertias[j].mass for j in range(1, self.model.njoints)))

    def gravity(self, q_rad: np.ndarray) -> np.ndarray:
        """g(q) (7,) Nm: the joint torque that holds the leader still against gravity."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, q_rad).copy()

    def gravity_regressor(self, q_rad: np.ndarray) -> np.ndarray:
        """Y(q) (7, 28) with ``g(q) = Y(q) @ gravity_parameters``."""
        full = self._pin.computeJointTorqueRegressor(
            self.model, self.data, np.asarray(q_rad, float), self._zeros, self._zeros
        )  # (7, 10 * 7): [m, mc, I] per body; at rest only m and mc matter
        return full.reshape(N_LINKS, N_LINKS, 10)[:, :, :PARAMS_PER_LINK].reshape(N_LINKS, -1)

    @property
    def gravity_parameters(self) -> np.ndarray:
        """(28,) per link [m, m c_x, m c_y, m c_z]."""
        rows = [
            self.model.inertias[j].toDynamicParameters()[:PARAMS_PER_LINK]
            for j in range(1, self.model.njoints)
        ]
        return np.concatenate(rows)

    def with_gravity_parameters(self, params: np.ndarray) -> LeaderModel:
        """A copy whose link masses and centres of mass are ``params`` (28,).

        Each link keeps its rotational inertia about its centre of mass (gravity does not
        depend on it). A non-positive mass is refused: no rigid body has one, so a fit that
        gives one has been fed bad data.
        """
        p = np.asarray(params, dtype=float).reshape(N_LINKS, PARAMS_PER_LINK)
        if np.any(p[:, 0] <= 0) or not np.all(np.isfinite(p)):
            raise ValueError(f"link masses must be finite and > 0, got {p[:, 0]}")
        other = LeaderModel.__new__(LeaderModel)
        other.__dict__.update(self.__dict__)
        other.model = self.model.copy()
        for j in range(1, other.model.njoints):
            mass, first_moment = p[j - 1, 0], p[j - 1, 1:]
            old = other.model.inertias[j]
            other.model.inertias[j] = self._pin.Inertia(mass, first_moment / mass, old.inertia)
        other.data = other.model.createData()
        return other

    def handle_jacobian(self, q_rad: np.ndarray) -> np.ndarray:
        """(6, 7) Jacobian of the handle, base-aligned: linear rows, then angular."""
        pin = self._pin
        return pin.computeFrameJacobian(
            self.model, self.data, q_rad, self._handle_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    def mass_matrix(self, q_rad: np.ndarray) -> np.ndarray:
        """M(q) (7, 7), symmetric, armature included."""
        m = self._pin.crba(self.model, self.data, q_rad).copy()
        return np.triu(m) + np.triu(m, 1).T

    def nonlinear_effects(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """C(q, dq) dq + g(q) (7,) Nm."""
        return self._pin.nonLinearEffects(self.model, self.data, q_rad, dq_rad_s).copy()
