"""Door Opening: turn a lever handle to free the latch, then pull the door open on its hinge."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np

from gelloforce.sim.tasks._mjutil import check_positive, check_range, harden_friction, quat_from_yaw
from gelloforce.sim.tasks.base import SimTask, check_seed


@dataclass(frozen=True)
class DoorGeometry:
    """Door, frame, handle and latch (lengths in m, in the door frame F).

    F has its origin on the table top under the middle of the doorway; the door faces
    -x_F (the robot, when yaw is 0), the hinge is the vertical line at y_F = -panel
    half-width on the panel's mid-plane, the door opens toward -x_F (it is pulled).

    The latch is physical: a bolt box on the handle's body sticks out of the door's free
    edge; a strike block on the frame sits in front of it (-x_F side). Pulling presses the
    bolt against the strike. Turning the lever down by ``latch_release_rad`` swings the
    bolt (which turns with the handle spindle, about x_F) up over the strike, and the door
    swings free. A preloaded joint spring returns the handle to rest.
    """

    panel_half_width_m: float = 0.12
    panel_half_thickness_m: float = 0.01
    panel_half_height_m: float = 0.15
    panel_bottom_gap_m: float = 0.005
    """Air under the door so it never drags on the table."""
    panel_density_kg_m3: float = 500.0
    handle_height_m: float = 0.16
    """Spindle height above the table top."""
    handle_inset_m: float = 0.03
    """Spindle distance from the door's free edge."""
    spindle_length_m: float = 0.05
    """From the panel's mid-plane to the lever's mid-plane, toward -x_F."""
    spindle_radius_m: float = 0.008
    lever_length_m: float = 0.10
    """From the spindle toward the hinge side."""
    lever_half_section_m: float = 0.01
    """Half of the lever's square cross-section: the fingers close on 0.02 m."""
    bolt_length_m: float = 0.06
    """From the spindle axis to the bolt's tip, toward the free edge (+y_F)."""
    bolt_half_depth_m: float = 0.006
    """Half the bolt's extent along x_F (the pull direction)."""
    bolt_half_height_m: float = 0.005
    strike_gap_m: float = 0.002
    """Free play between bolt and strike: the latched door moves only a few mrad."""
    strike_edge_clearance_m: float = 0.007
    """Gap between the door's free edge and the strike/jamb (the door swings past)."""
    strike_half_depth_m: float = 0.009
    strike_half_height_m: float = 0.012
    jamb_half_width_m: float = 0.02
    frame_lift_m: float = 0.001
    """The frame floats this much above the table so it never collides with it."""
    handle_density_kg_m3: float = 700.0
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    latch_solref: tuple[float, float] = (0.004, 1.0)
    """Stiff bolt/strike contact (time constant 4 ms = 4 physics steps). MuJoCo's default
    20 ms lets the bolt sink over a millimetre into the strike on impact, and then the
    contact normal flips to the bolt's slanted face and the door slips open 0.05 rad of
    handle turn before the geometric release angle."""
    latch_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float):
                check_positive(name, value)
        if 2.0 * self.lever_half_section_m >= 0.06:
            raise ValueError("lever must be thinner than 0.06 m for the Panda's fingers")
        if self.bolt_length_m <= self.handle_inset_m + self.strike_edge_clearance_m:
            raise ValueError("the bolt must reach past the door edge into the strike")
        if self.handle_inset_m >= self.panel_half_width_m:
            raise ValueError("handle_inset_m must be inside the panel")

    @property
    def latch_release_rad(self) -> float:
        """Handle angle at which the bolt's lower edge rises above the strike.

        The bolt is a bar of half-height b turning with the spindle by phi. Over the strike
        (which starts at distance s from the spindle axis along y_F) its lower edge is at
        s*tan(phi) - b/cos(phi); the latch frees when that exceeds the strike's half-height.
        """
        s = self.handle_inset_m + self.strike_edge_clearance_m
        b = self.bolt_half_height_m
        h = self.strike_half_height_m
        low, high = 0.0, 0.5 * math.pi - 1e-6
        for _ in range(60):  # bisection: the lower-edge height grows monotonically in phi
            mid = 0.5 * (low + high)
            if s * math.tan(mid) - b / math.cos(mid) > h:
                high = mid
            else:
                low = mid
        return high


@dataclass(frozen=True)
class DoorOpeningConfig:
    """Door placement and joint dynamics (world frame, robot base at origin).

    The frame's origin is drawn in x 0.58..0.68 m, y -0.10..0.10 m and turned within
    +-15 degrees of facing the robot; with the handle 0.07 m in front of the panel that
    keeps the handle at x ~0.5..0.62 m, y within about +-0.2 m, and leaves room to pull.
    """

    geometry: DoorGeometry = field(default_factory=DoorGeometry)
    frame_x_range_m: tuple[float, float] = (0.58, 0.68)
    frame_y_range_m: tuple[float, float] = (-0.10, 0.10)
    nominal_yaw_rad: float = 0.0
    yaw_half_range_rad: float = math.radians(15.0)
    hinge_range_rad: tuple[float, float] = (0.0, 0.6)
    hinge_damping_nms: float = 1.0
    hinge_frictionloss_nm: float = 0.05
    handle_range_rad: tuple[float, float] = (0.0, 1.0)
    handle_stiffness_nm_per_rad: float = 0.4
    handle_preload_rad: float = 0.2
    """Spring rest angle below the lower limit, so the handle rests firmly at 0."""
    handle_damping_nms: float = 0.01
    success_hinge_rad: float = 0.3
    latched_hinge_max_rad: float = 0.05
    """Above this hinge angle the bolt is past the strike and the latch counts as open."""

    def __post_init__(self) -> None:
        check_range("frame_x_range_m", self.frame_x_range_m)
        check_range("frame_y_range_m", self.frame_y_range_m)
        check_range("hinge_range_rad", self.hinge_range_rad)
        check_range("handle_range_rad", self.handle_range_rad)
        if not 0.0 <= self.yaw_half_range_rad <= math.pi / 2:
            raise ValueError(
                f"yaw_half_range_rad must be in 0..pi/2, got {self.yaw_half_range_rad}"
            )
        for name in ("hinge_damping_nms", "handle_stiffness_nm_per_rad", "handle_damping_nms"):
            check_positive(name, getattr(self, name))
        if self.hinge_frictionloss_nm < 0.0 or self.handle_preload_rad < 0.0:
            raise ValueError("hinge_frictionloss_nm and handle_preload_rad must be >= 0")
        if self.hinge_range_rad[0] != 0.0:
            raise ValueError("the hinge range must start at 0 (door closed)")
        if not 0.0 < self.success_hinge_rad < self.hinge_range_rad[1]:
            raise ValueError(
                f"success_hinge_rad {self.success_hinge_rad} must lie inside the hinge range "
                f"{self.hinge_range_rad}"
            )
        release = self.geometry.latch_release_rad
        if not self.handle_range_rad[0] < release < self.handle_range_rad[1]:
            raise ValueError(
                f"the latch frees at {release:.3f} rad, outside the handle range "
                f"{self.handle_range_rad}: the door could never open"
            )


class DoorOpening(SimTask):
    """A latched door on a hinge, in a frame placed by a mocap body.

    The frame is a mocap body so ``reset`` can move and turn the whole door by writing
    ``data.mocap_pos``/``mocap_quat`` without recompiling; the door's hinge and the
    handle's hinge are ordinary joints below it and work in the moved frame.

    Success: the hinge angle reaches ``success_hinge_rad`` (0.3 rad). The gripper's state
    does not matter.
    """

    name: ClassVar[str] = "door_opening"
    description: ClassVar[str] = (
        "Turn the door handle to release the latch, then pull the door open."
    )
    success_criterion: ClassVar[str] = "The door's hinge is opened to at least 0.3 rad."

    def __init__(self, config: DoorOpeningConfig | None = None) -> None:
        super().__init__()
        self.config = config or DoorOpeningConfig()

    # --- build ------------------------------------------------------------------------

    def build(self, spec: mujoco.MjSpec, table_top_z: float) -> None:
        self._remember_table(table_top_z)
        harden_friction(spec)  # the object is carried/pulled by a pinch; see _mjutil
        cfg, geo = self.config, self.config.geometry
        # Joint ranges and spring references are read in the spec's angle unit; the
        # default MjSpec uses degrees, a URDF-based scene may use radians.
        self._deg = math.degrees(1.0) if spec.compiler.degree else 1.0
        x0 = 0.5 * sum(cfg.frame_x_range_m)
        y0 = 0.5 * sum(cfg.frame_y_range_m)
        frame = spec.worldbody.add_body(
            name=self._part("frame"),
            pos=[x0, y0, table_top_z],
            quat=quat_from_yaw(cfg.nominal_yaw_rad).tolist(),
            mocap=True,
        )
        self._add_frame_geoms(frame, geo)

        w, t = geo.panel_half_width_m, geo.panel_half_thickness_m
        panel_z = geo.panel_bottom_gap_m + geo.panel_half_height_m
        door = frame.add_body(name=self._part("door"), pos=[0.0, -w, panel_z])
        door.add_joint(
            name=self._part("hinge"),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            range=[self._deg * a for a in cfg.hinge_range_rad],
            damping=cfg.hinge_damping_nms,
            frictionloss=cfg.hinge_frictionloss_nm,
            armature=0.001,
        )
        door.add_geom(
            name=self._part("panel"),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[t, w, geo.panel_half_height_m],
            pos=[0.0, w, 0.0],
            density=geo.panel_density_kg_m3,
            friction=list(geo.friction),
            rgba=[0.55, 0.35, 0.2, 1.0],
        )
        door.add_site(name=self._part("hinge_site"))
        spindle_y = 2.0 * w - geo.handle_inset_m
        handle = door.add_body(
            name=self._part("handle"), pos=[0.0, spindle_y, geo.handle_height_m - panel_z]
        )
        self._add_handle(handle, geo, cfg)

    def _add_frame_geoms(self, frame: mujoco.MjsBody, geo: DoorGeometry) -> None:
        w, t = geo.panel_half_width_m, geo.panel_half_thickness_m
        top_z = geo.panel_bottom_gap_m + 2.0 * geo.panel_half_height_m
        jamb_y = w + geo.strike_edge_clearance_m + geo.jamb_half_width_m
        post_half_z = 0.5 * (top_z - geo.frame_lift_m)
        post_z = geo.frame_lift_m + post_half_z
        grey = [0.75, 0.75, 0.75, 1.0]
        box = mujoco.mjtGeom.mjGEOM_BOX
        # Latch-side jamb behind the door plane (+x_F): the door stop. The bolt turns in
        # the panel's plane at x_F = 0 and never reaches it.
        frame.add_geom(
            name=self._part("jamb"),
            type=box,
            size=[t, geo.jamb_half_width_m, post_half_z],
            pos=[2.0 * t, jamb_y, post_z],
            rgba=grey,
        )
        # Hinge-side post, same depth.
        frame.add_geom(
            name=self._part("hinge_post"),
            type=box,
            size=[t, geo.jamb_half_width_m, post_half_z],
            pos=[2.0 * t, -jamb_y, post_z],
            rgba=grey,
        )
        # Lintel over the doorway.
        frame.add_geom(
            name=self._part("lintel"),
            type=box,
            size=[t, jamb_y + geo.jamb_half_width_m, 0.01],
            pos=[2.0 * t, 0.0, top_z + 0.01],
            rgba=grey,
        )
        # Strike on the pull side of the bolt: what holds the door shut.
        strike_inner_y = w + geo.strike_edge_clearance_m
        strike_x = -(geo.bolt_half_depth_m + geo.strike_gap_m + geo.strike_half_depth_m)
        frame.add_geom(
            name=self._part("strike"),
            type=box,
            size=[geo.strike_half_depth_m, geo.jamb_half_width_m, geo.strike_half_height_m],
            pos=[strike_x, strike_inner_y + geo.jamb_half_width_m, geo.handle_height_m],
            friction=[0.3, 0.005, 0.0001],
            solref=list(geo.latch_solref),
            solimp=list(geo.latch_solimp),
            rgba=[0.3, 0.3, 0.35, 1.0],
        )

    def _add_handle(
        self, handle: mujoco.MjsBody, geo: DoorGeometry, cfg: DoorOpeningConfig
    ) -> None:
        handle.add_joint(
            name=self._part("handle_hinge"),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[1.0, 0.0, 0.0],  # positive turn: lever down, bolt up
            range=[self._deg * a for a in cfg.handle_range_rad],
            stiffness=cfg.handle_stiffness_nm_per_rad,
            springref=-self._deg * cfg.handle_preload_rad,
            damping=cfg.handle_damping_nms,
            armature=0.0005,
        )
        rgba = [0.85, 0.8, 0.3, 1.0]
        x_lever = -geo.spindle_length_m
        handle.add_geom(
            name=self._part("spindle"),
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, 0.0, 0.0, x_lever, 0.0, 0.0],
            size=[geo.spindle_radius_m, 0.0, 0.0],
            density=geo.handle_density_kg_m3,
            rgba=rgba,
        )
        s = geo.lever_half_section_m
        handle.add_geom(
            name=self._part("lever"),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[s, 0.5 * geo.lever_length_m, s],
            pos=[x_lever, -0.5 * geo.lever_length_m, 0.0],
            density=geo.handle_density_kg_m3,
            condim=4,
            friction=list(geo.friction),
            rgba=rgba,
        )
        handle.add_geom(
            name=self._part("bolt"),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[geo.bolt_half_depth_m, 0.5 * geo.bolt_length_m, geo.bolt_half_height_m],
            pos=[0.0, 0.5 * geo.bolt_length_m, 0.0],
            density=geo.handle_density_kg_m3,
            friction=[0.3, 0.005, 0.0001],
            solref=list(geo.latch_solref),
            solimp=list(geo.latch_solimp),
            rgba=[0.3, 0.3, 0.35, 1.0],
        )
        handle.add_site(name=self._part("spindle_axis"))
        # Where to grasp or press: 70 % of the way out along the lever.
        handle.add_site(
            name=self._part("handle_grasp"), pos=[x_lever, -0.7 * geo.lever_length_m, 0.0]
        )

    # --- bind / reset -----------------------------------------------------------------

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        del data
        obj = mujoco.mjtObj
        frame = self._id(model, obj.mjOBJ_BODY, "frame")
        self._mocap = int(model.body_mocapid[frame])
        if self._mocap < 0:
            raise ValueError(f"{self._part('frame')} must be a mocap body")
        self._frame_body = frame
        self._door_body = self._id(model, obj.mjOBJ_BODY, "door")
        self._handle_body = self._id(model, obj.mjOBJ_BODY, "handle")
        hinge = self._id(model, obj.mjOBJ_JOINT, "hinge")
        handle = self._id(model, obj.mjOBJ_JOINT, "handle_hinge")
        self._hinge_joint, self._handle_joint = hinge, handle
        self._hinge_q, self._hinge_v = int(model.jnt_qposadr[hinge]), int(model.jnt_dofadr[hinge])
        self._handle_q, self._handle_v = (
            int(model.jnt_qposadr[handle]),
            int(model.jnt_dofadr[handle]),
        )
        self._grasp_site = self._id(model, obj.mjOBJ_SITE, "handle_grasp")
        self._spindle_site = self._id(model, obj.mjOBJ_SITE, "spindle_axis")
        self._bound_model = model

    def sample_pose(self, seed: int) -> tuple[np.ndarray, float]:
        """The frame's (x, y) (m) and yaw (rad) for an episode seed; pure, no model needed."""
        rng = np.random.default_rng(check_seed(seed))
        cfg = self.config
        xy = np.array([rng.uniform(*cfg.frame_x_range_m), rng.uniform(*cfg.frame_y_range_m)])
        yaw = cfg.nominal_yaw_rad + rng.uniform(-cfg.yaw_half_range_rad, cfg.yaw_half_range_rad)
        return xy, float(yaw)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, seed: int) -> None:
        self._check_model(model)
        xy, yaw = self.sample_pose(seed)
        self.place_door(model, data, xy, yaw)

    def place_door(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        xy_m: np.ndarray,
        yaw_rad: float,
        hinge_rad: float = 0.0,
        handle_rad: float = 0.0,
    ) -> None:
        """Set the frame pose and both joint angles by hand, at rest, and run ``mj_forward``."""
        self._check_model(model)
        data.mocap_pos[self._mocap] = [float(xy_m[0]), float(xy_m[1]), self.table_top_z]
        data.mocap_quat[self._mocap] = quat_from_yaw(yaw_rad)
        data.qpos[self._hinge_q] = hinge_rad
        data.qpos[self._handle_q] = handle_rad
        for v in (self._hinge_v, self._handle_v):
            data.qvel[v] = 0.0
            data.qacc_warmstart[v] = 0.0
        mujoco.mj_forward(model, data)

    # --- queries ----------------------------------------------------------------------

    def _angles(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float, bool]:
        self._check_model(model)
        hinge = float(data.qpos[self._hinge_q])
        handle = float(data.qpos[self._handle_q])
        latched = (
            handle < self.config.geometry.latch_release_rad
            and hinge < self.config.latched_hinge_max_rad
        )
        return hinge, handle, latched

    def success(
        self, model: mujoco.MjModel, data: mujoco.MjData, gripper_open: bool | None = None
    ) -> bool:
        """Hinge at or past ``success_hinge_rad``; ``gripper_open`` is ignored."""
        del gripper_open
        hinge, _, _ = self._angles(model, data)
        return hinge >= self.config.success_hinge_rad

    def metrics(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        hinge, handle, latched = self._angles(model, data)
        return {
            "hinge_rad": hinge,
            "handle_rad": handle,
            "handle_turn_fraction": min(handle / self.config.geometry.latch_release_rad, 1.0),
            "latched": float(latched),
            "open_fraction": min(hinge / self.config.success_hinge_rad, 1.0),
        }

    def describe_failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        """Why an episode that ended here failed, in words for a report."""
        return self.failure_from_metrics(self.metrics(model, data))

    def failure_from_metrics(self, metrics: Mapping[str, float]) -> str:
        """The words of :meth:`describe_failure` from a stored :meth:`metrics` dict, so a
        result file written before the words existed can be described the same way."""
        # Rounded down: 49.6 % is not "50 %", nor 99.96 % short of release "100.0 %".
        turned = math.floor(1000 * max(metrics["handle_turn_fraction"], 0.0)) / 10
        opened = math.floor(100 * max(metrics["open_fraction"], 0.0))
        if metrics["open_fraction"] >= 1.0:
            return "not a failure: the door is open"
        if metrics["latched"]:
            if turned < 50:
                return (
                    f"the handle was hardly turned ({int(turned)} % of the release): still latched"
                )
            if turned >= 95:
                return f"the handle stopped just short of release ({turned:.1f} %): still latched"
            return f"the handle was turned {int(turned)} % of the way to release: still latched"
        return f"unlatched, but the door swung only {opened} % of the angle needed"

    env_state_names: ClassVar[tuple[str, ...]] = (
        "handle_x_m",
        "handle_y_m",
        "handle_z_m",
        "frame_yaw_cos",
        "frame_yaw_sin",
        "hinge_rad",
        "handle_rad",
    )

    def env_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Lever grasp point (world, m), the frame's heading, hinge and handle angles."""
        hinge, handle, _latched = self._angles(model, data)
        grasp = data.site_xpos[self._grasp_site]
        x_axis = data.xmat[self._frame_body].reshape(3, 3)[:, 0]
        yaw = float(np.arctan2(x_axis[1], x_axis[0]))
        return np.array([*grasp, np.cos(yaw), np.sin(yaw), hinge, handle])

    def targets(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Keys: ``handle_pos`` (grasp/press point on the lever), ``handle_axis`` (unit,
        spindle axis; turning positively about it frees the latch), ``handle_press_dir``
        (unit, how the grasp point moves when the handle turns to unlatch: down),
        ``lever_dir`` (unit, spindle to lever tip), ``spindle_pos``, ``hinge_pos``,
        ``hinge_axis`` (unit; opening is positive about it), ``pull_dir`` (unit, how the
        grasp point moves when the door opens), ``door_normal`` (unit, out of the
        robot-side face), ``frame_pos``/``frame_quat``, ``hinge_rad``, ``handle_rad``,
        ``latch_release_rad``, ``success_hinge_rad``, ``latched`` (1.0 or 0.0).
        """
        hinge, handle, latched = self._angles(model, data)
        j_hinge, j_handle = self._hinge_joint, self._handle_joint
        hinge_pos = data.xanchor[j_hinge].copy()
        hinge_axis = data.xaxis[j_hinge].copy()
        spindle_pos = data.site_xpos[self._spindle_site].copy()
        handle_axis = data.xaxis[j_handle].copy()
        grasp = data.site_xpos[self._grasp_site].copy()
        door_rot = data.xmat[self._door_body].reshape(3, 3)
        handle_rot = data.xmat[self._handle_body].reshape(3, 3)
        return {
            "handle_pos": grasp,
            "handle_axis": handle_axis,
            "handle_press_dir": _unit(np.cross(handle_axis, grasp - data.xanchor[j_handle])),
            "lever_dir": -handle_rot[:, 1].copy(),
            "spindle_pos": spindle_pos,
            "hinge_pos": hinge_pos,
            "hinge_axis": hinge_axis,
            "pull_dir": _unit(np.cross(hinge_axis, grasp - hinge_pos)),
            "door_normal": -door_rot[:, 0].copy(),
            "frame_pos": data.xpos[self._frame_body].copy(),
            "frame_quat": data.xquat[self._frame_body].copy(),
            "hinge_rad": np.array(hinge),
            "handle_rad": np.array(handle),
            "latch_release_rad": np.array(self.config.geometry.latch_release_rad),
            "success_hinge_rad": np.array(self.config.success_hinge_rad),
            "latched": np.array(float(latched)),
        }


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0.0 else v
