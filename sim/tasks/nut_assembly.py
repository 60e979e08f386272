"""Nut Assembly: pick a round nut up by its handle and drop it over a round peg."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np

from gelloforce.sim.tasks._mjutil import (
    check_positive,
    check_range,
    harden_friction,
    quat_from_yaw,
    touched_by_moving_body,
    yaw_of_axis,
)
from gelloforce.sim.tasks.base import SimTask, check_seed


@dataclass(frozen=True)
class NutGeometry:
    """Sizes after robosuite's RoundNut and round peg (all lengths in m).

    The ring is ``ring_segments`` boxes around a hole whose inscribed radius
    (``ring_center_radius_m - ring_radial_half_m`` = 0.034 m) clearly exceeds the peg's
    0.02 m: MuJoCo collides convex shapes only, so a hole has to be made of pieces, and a
    7 mm gap all round lets a released nut slide down without jamming.
    """

    ring_center_radius_m: float = 0.042
    ring_radial_half_m: float = 0.008
    ring_half_height_m: float = 0.01
    ring_segments: int = 8
    handle_half_length_m: float = 0.03
    """Along the handle, outward from the ring."""
    handle_half_width_m: float = 0.015
    """Across the handle: the fingers close on 0.03 m, well inside the Panda's 0.08 m. Wider
    than robosuite's because the simulated hand's grip force grows with finger travel."""
    handle_half_height_m: float = 0.015
    """Taller than the ring so fingertips grasp it above the table."""
    peg_radius_m: float = 0.02
    peg_height_m: float = 0.10
    density_kg_m3: float = 400.0
    """A plastic nut of about 0.06 kg: light enough that a pinch on the handle carries the
    ring's moment, heavy enough to stay put on the table."""
    friction: tuple[float, float, float] = (1.0, 0.02, 0.0001)
    """Sliding, torsional, rolling. condim 4 with a 0.02 m torsional coefficient (MuJoCo
    takes the larger of the two geoms') so a pinch on the handle resists the ring's
    weight turning the nut about the finger axis."""

    def __post_init__(self) -> None:
        for name in (
            "ring_center_radius_m",
            "ring_radial_half_m",
            "ring_half_height_m",
            "handle_half_length_m",
            "handle_half_width_m",
            "handle_half_height_m",
            "peg_radius_m",
            "peg_height_m",
            "density_kg_m3",
        ):
            check_positive(name, getattr(self, name))
        if self.ring_segments < 6:
            raise ValueError(
                f"ring_segments must be >= 6 to close the ring, got {self.ring_segments}"
            )
        if self.hole_clearance_m < 0.005:
            raise ValueError(
                f"hole radius {self.hole_radius_m:.4f} m leaves {self.hole_clearance_m:.4f} m "
                f"around the {self.peg_radius_m} m peg; need at least 0.005 m"
            )
        if 2.0 * self.handle_half_width_m >= 0.06:
            raise ValueError("handle must be thinner than 0.06 m for the Panda's fingers")
        if self.handle_half_height_m < self.ring_half_height_m:
            raise ValueError("handle_half_height_m must be >= ring_half_height_m")
        if self.peg_height_m <= 2.0 * self.ring_half_height_m:
            raise ValueError("the peg must be taller than the ring to pass through it")

    @property
    def hole_radius_m(self) -> float:
        """Radius of the circle inscribed in the ring's inner faces."""
        return self.ring_center_radius_m - self.ring_radial_half_m

    @property
    def hole_clearance_m(self) -> float:
        """Gap between the peg and the ring when centred."""
        return self.hole_radius_m - self.peg_radius_m

    @property
    def ring_outer_radius_m(self) -> float:
        return self.ring_center_radius_m + self.ring_radial_half_m

    @property
    def handle_offset_m(self) -> np.ndarray:
        """Handle centre (the grasp point) in the nut frame (origin: ring centre)."""
        return np.array(
            [
                self.ring_outer_radius_m + self.handle_half_length_m,
                0.0,
                self.handle_half_height_m - self.ring_half_height_m,
            ]
        )

    @property
    def reach_m(self) -> float:
        """Radius around the nut's centre that contains all of it (handle corners)."""
        tip = self.ring_outer_radius_m + 2.0 * self.handle_half_length_m
        return math.hypot(tip, self.handle_half_width_m)


@dataclass(frozen=True)
class NutAssemblyConfig:
    """Where the peg stands and how the nut is scattered (world frame, robot base at origin).

    Defaults keep everything in the Panda's comfortable workspace (x 0.4..0.7 m, |y| <=
    0.2 m): the peg to the robot's left, the nut to its right, the handle turned toward
    the robot within +-45 degrees so a top-down grasp never needs the wrist's limits.
    """

    geometry: NutGeometry = field(default_factory=NutGeometry)
    peg_xy_m: tuple[float, float] = (0.56, 0.14)
    nut_x_range_m: tuple[float, float] = (0.50, 0.62)
    nut_y_range_m: tuple[float, float] = (-0.16, -0.02)
    nominal_yaw_rad: float = math.pi
    """Nut yaw at the middle of its range; pi points the handle at the robot (-x)."""
    yaw_half_range_rad: float = math.pi / 4
    on_peg_tolerance_m: float = 0.002
    """Extra slack on the centring test beyond the physical clearance (sensor-free slack)."""
    max_tilt_rad: float = 0.35
    """A seated nut lies flat; more tilt than this means it is resting on the peg's top."""

    def __post_init__(self) -> None:
        check_range("nut_x_range_m", self.nut_x_range_m)
        check_range("nut_y_range_m", self.nut_y_range_m)
        if not 0.0 <= self.yaw_half_range_rad <= math.pi:
            raise ValueError(f"yaw_half_range_rad must be in 0..pi, got {self.yaw_half_range_rad}")
        check_positive("on_peg_tolerance_m", self.on_peg_tolerance_m)
        check_positive("max_tilt_rad", self.max_tilt_rad)
        # Every nut the ranges allow must clear the peg, or a reset could start the nut
        # inside it and MuJoCo would shoot it away on the first step.
        gap = _box_point_distance(self.nut_x_range_m, self.nut_y_range_m, self.peg_xy_m)
        needed = self.geometry.reach_m + self.geometry.peg_radius_m + 0.005
        if gap < needed:
            raise ValueError(
                f"nut placement range comes within {gap:.3f} m of the peg; the nut needs "
                f"{needed:.3f} m to never overlap it"
            )


def _box_point_distance(
    x_range: tuple[float, float], y_range: tuple[float, float], point: tuple[float, float]
) -> float:
    dx = max(x_range[0] - point[0], 0.0, point[0] - x_range[1])
    dy = max(y_range[0] - point[1], 0.0, point[1] - y_range[1])
    return math.hypot(dx, dy)


class NutAssembly(SimTask):
    """A free round nut with a handle and a round peg fixed to the table.

    Success: the peg passes through the whole ring (nut centred on the peg, its top below
    the peg's top, lying flat) and the gripper has let go of the nut.
    """

    name: ClassVar[str] = "nut_assembly"
    description: ClassVar[str] = "Pick up the round nut by its handle and put it on the round peg."
    success_criterion: ClassVar[str] = (
        "The peg is fully inside the nut (nut seated down the peg) and the gripper has released it."
    )

    def __init__(self, config: NutAssemblyConfig | None = None) -> None:
        super().__init__()
        self.config = config or NutAssemblyConfig()

    # --- build ------------------------------------------------------------------------

    def build(self, spec: mujoco.MjSpec, table_top_z: float) -> None:
        self._remember_table(table_top_z)
        harden_friction(spec)  # the object is carried/pulled by a pinch; see _mjutil
        geo = self.config.geometry
        px, py = self.config.peg_xy_m

        peg = spec.worldbody.add_body(
            name=self._part("peg"), pos=[px, py, table_top_z + 0.5 * geo.peg_height_m]
        )
        peg.add_geom(
            name=self._part("peg_geom"),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[geo.peg_radius_m, 0.5 * geo.peg_height_m, 0.0],
            friction=list(geo.friction),
            rgba=[0.55, 0.55, 0.6, 1.0],
        )
        peg.add_site(name=self._part("peg_top"), pos=[0.0, 0.0, 0.5 * geo.peg_height_m])

        x0 = 0.5 * sum(self.config.nut_x_range_m)
        y0 = 0.5 * sum(self.config.nut_y_range_m)
        nut = spec.worldbody.add_body(
            name=self._part("nut"),
            pos=[x0, y0, table_top_z + geo.ring_half_height_m],
            quat=quat_from_yaw(self.config.nominal_yaw_rad).tolist(),
        )
        nut.add_freejoint(name=self._part("nut_free"))
        self._add_ring(nut, geo)
        handle_pos = geo.handle_offset_m
        nut.add_geom(
            name=self._part("handle"),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[geo.handle_half_length_m, geo.handle_half_width_m, geo.handle_half_height_m],
            pos=handle_pos.tolist(),
            density=geo.density_kg_m3,
            condim=4,
            friction=list(geo.friction),
            rgba=[0.8, 0.45, 0.1, 1.0],
        )
        nut.add_site(name=self._part("handle_grasp"), pos=handle_pos.tolist())
        nut.add_site(name=self._part("nut_center"))

    def _add_ring(self, nut: mujoco.MjsBody, geo: NutGeometry) -> None:
        n = geo.ring_segments
        # Tangential half-length closes the polygon at the outer radius; the inner corners
        # overlap, which is harmless within one body.
        half_tangent = geo.ring_outer_radius_m * math.tan(math.pi / n)
        for k in range(n):
            angle = 2.0 * math.pi * k / n
            nut.add_geom(
                name=self._part(f"ring_{k}"),
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[geo.ring_radial_half_m, half_tangent, geo.ring_half_height_m],
                pos=[
                    geo.ring_center_radius_m * math.cos(angle),
                    geo.ring_center_radius_m * math.sin(angle),
                    0.0,
                ],
                quat=quat_from_yaw(angle).tolist(),
                density=geo.density_kg_m3,
                condim=4,
                friction=list(geo.friction),
                rgba=[0.8, 0.45, 0.1, 1.0],
            )

    # --- bind / reset -----------------------------------------------------------------

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        del data  # ids live in the model
        obj = mujoco.mjtObj
        self._nut_body = self._id(model, obj.mjOBJ_BODY, "nut")
        joint = self._id(model, obj.mjOBJ_JOINT, "nut_free")
        self._qpos_adr = int(model.jnt_qposadr[joint])
        self._dof_adr = int(model.jnt_dofadr[joint])
        self._nut_geoms = {
            g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == self._nut_body
        }
        self._peg_body = self._id(model, obj.mjOBJ_BODY, "peg")
        self._peg_top_site = self._id(model, obj.mjOBJ_SITE, "peg_top")
        self._handle_site = self._id(model, obj.mjOBJ_SITE, "handle_grasp")
        self._bound_model = model

    def sample_pose(self, seed: int) -> tuple[np.ndarray, float]:
        """The nut's (x, y) (m) and yaw (rad) for an episode seed; pure, no model needed."""
        rng = np.random.default_rng(check_seed(seed))
        cfg = self.config
        xy = np.array([rng.uniform(*cfg.nut_x_range_m), rng.uniform(*cfg.nut_y_range_m)])
        yaw = cfg.nominal_yaw_rad + rng.uniform(-cfg.yaw_half_range_rad, cfg.yaw_half_range_rad)
        return xy, float(yaw)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, seed: int) -> None:
        self._check_model(model)
        xy, yaw = self.sample_pose(seed)
        self.place_nut(model, data, np.array([xy[0], xy[1], self._resting_z()]), yaw)

    def place_nut(
        self, model: mujoco.MjModel, data: mujoco.MjData, pos: np.ndarray, yaw_rad: float
    ) -> None:
        """Set the nut's pose by hand (at rest, upright) and run ``mj_forward``.

        Used by ``reset`` and by tests and tools that need a specific state.
        """
        self._check_model(model)
        q = self._qpos_adr
        data.qpos[q : q + 3] = np.asarray(pos, dtype=float)
        data.qpos[q + 3 : q + 7] = quat_from_yaw(yaw_rad)
        d = self._dof_adr
        data.qvel[d : d + 6] = 0.0
        data.qacc_warmstart[d : d + 6] = 0.0
        mujoco.mj_forward(model, data)

    def _resting_z(self) -> float:
        return self.table_top_z + self.config.geometry.ring_half_height_m

    # --- queries ----------------------------------------------------------------------

    def _state(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        self._check_model(model)
        geo = self.config.geometry
        nut_pos = data.xpos[self._nut_body]
        peg_top = data.site_xpos[self._peg_top_site]
        nut_z_axis = data.xmat[self._nut_body].reshape(3, 3)[:, 2]
        xy_dist = float(np.linalg.norm(nut_pos[:2] - peg_top[:2]))
        ring_top_z = float(nut_pos[2]) + geo.ring_half_height_m
        ring_bottom_z = float(nut_pos[2]) - geo.ring_half_height_m
        tilt = float(math.acos(min(1.0, max(-1.0, float(nut_z_axis[2])))))
        on_peg = (
            xy_dist <= geo.hole_clearance_m + self.config.on_peg_tolerance_m
            and ring_top_z < float(peg_top[2])
            and tilt <= self.config.max_tilt_rad
        )
        touched = touched_by_moving_body(model, data, self._nut_geoms, {self._nut_body})
        return {
            "nut_peg_xy_dist_m": xy_dist,
            "peg_top_above_ring_m": float(peg_top[2]) - ring_top_z,
            "nut_height_above_table_m": ring_bottom_z - self.table_top_z,
            "nut_tilt_rad": tilt,
            "on_peg": float(on_peg),
            "nut_touched": float(touched),
        }

    def success(
        self, model: mujoco.MjModel, data: mujoco.MjData, gripper_open: bool | None = None
    ) -> bool:
        """Nut seated on the peg and let go.

        "Let go" means no moving body (finger, robot link) touches the nut in the current
        contacts; if the caller passes ``gripper_open=False`` the nut is still held by
        definition, whatever the contacts say.
        """
        state = self._state(model, data)
        released = gripper_open is not False and not state["nut_touched"]
        return bool(state["on_peg"]) and released

    def metrics(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        return self._state(model, data)

    def describe_failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        """Why an episode that ended here failed, in words for a report."""
        return self.failure_from_metrics(self._state(model, data))

    def failure_from_metrics(self, metrics: Mapping[str, float]) -> str:
        """The words of :meth:`describe_failure` (for an episode that failed) from a
        stored :meth:`metrics` dict, so a result file written before the words existed
        can be described the same way."""
        dist_cm = 100 * metrics["nut_peg_xy_dist_m"]
        lifted = metrics["nut_height_above_table_m"] > 0.01
        held = bool(metrics["nut_touched"])
        if metrics["on_peg"]:
            # Untouched on the peg fails only when the gripper was still commanded
            # closed (success() with gripper_open=False), which the metrics do not hold.
            return (
                "the nut is on the peg but still held (not let go)"
                if held
                else "the nut is on the peg, but the gripper had not opened"
            )
        if lifted and held:
            return f"the nut is still in the gripper, {dist_cm:.1f} cm from the peg"
        if lifted and dist_cm < 3.0 and metrics["nut_tilt_rad"] > self.config.max_tilt_rad:
            tilt = math.degrees(metrics["nut_tilt_rad"])
            return f"the nut is jammed on the peg's top, tilted {tilt:.0f} deg"
        if not lifted:  # the end state cannot tell "never lifted" from "put back down"
            touching = ", touched by the robot" if held else ""
            return f"the nut ends on the table{touching}, {dist_cm:.1f} cm from the peg"
        return f"the nut was dropped {dist_cm:.1f} cm from the peg"

    env_state_names: ClassVar[tuple[str, ...]] = (
        "nut_x_m",
        "nut_y_m",
        "nut_z_m",
        "nut_yaw_cos",
        "nut_yaw_sin",
    )

    def env_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Nut centre (world, m) and the handle's heading as (cos, sin): the peg is fixed."""
        self._check_model(model)
        nut_pos = data.xpos[self._nut_body]
        yaw = yaw_of_axis(data.xmat[self._nut_body].reshape(3, 3)[:, 0])
        return np.array([*nut_pos, np.cos(yaw), np.sin(yaw)])

    def targets(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Keys: ``nut_pos`` (ring centre), ``nut_quat`` (w, x, y, z), ``nut_yaw_rad`` (heading
        of the handle),
        ``handle_pos`` (grasp point, handle centre), ``handle_axis`` (unit, along the
        handle away from the ring), ``grasp_closing_axis`` (unit, the direction the
        fingers close along), ``handle_offset`` (handle_pos - nut_pos),
        ``peg_top``, ``place_handle_pos`` (where the grasp point is once the nut sits on
        the table around the peg with its current yaw), ``handle_half_width_m``.
        """
        self._check_model(model)
        geo = self.config.geometry
        nut_pos = data.xpos[self._nut_body].copy()
        rot = data.xmat[self._nut_body].reshape(3, 3)
        handle_pos = data.site_xpos[self._handle_site].copy()
        handle_axis = rot[:, 0].copy()
        peg_top = data.site_xpos[self._peg_top_site].copy()
        offset = handle_pos - nut_pos
        place = np.array(
            [peg_top[0] + offset[0], peg_top[1] + offset[1], self._resting_z() + offset[2]]
        )
        return {
            "nut_pos": nut_pos,
            "nut_quat": data.xquat[self._nut_body].copy(),
            "nut_yaw_rad": np.array(yaw_of_axis(handle_axis)),
            "handle_pos": handle_pos,
            "handle_axis": handle_axis,
            "grasp_closing_axis": rot[:, 1].copy(),
            "handle_offset": offset,
            "peg_top": peg_top,
            "place_handle_pos": place,
            "handle_half_width_m": np.array(geo.handle_half_width_m),
        }
