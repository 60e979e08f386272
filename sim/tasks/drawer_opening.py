"""Drawer Opening: grasp the top drawer's handle and pull the drawer out on its slide.

The paper's task where force inputs helped most. A grasp that closes beside the handle
and one that closes on it look nearly the same to a camera, but only the good one feels
the slide's friction when the hand pulls back: the joint torques (``tau_ext``) are the
cue that tells a policy it must go back and grasp again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np

from gelloforce.sim.tasks._mjutil import check_positive, check_range, harden_friction
from gelloforce.sim.tasks.base import SimTask, TaskNotBoundError, check_seed


@dataclass(frozen=True)
class ChestGeometry:
    """Chest, top drawer and handle (lengths in m, in the chest frame F).

    F has its origin on the table top under the middle of the chest's front face; the
    chest faces -x_F (the robot) and extends toward +x_F. The top drawer slides out
    along -x_F. The handle is a horizontal bar along y_F, held ``handle_standoff_m`` in
    front of the drawer front by two posts: a top-down pinch closes across it (fingers
    along x_F), so pulling presses the back finger against the bar, not on friction.
    The chest's top stays below the hand's palm when the fingertips are at the bar.
    """

    half_width_m: float = 0.15
    depth_m: float = 0.24
    height_m: float = 0.18
    wall_m: float = 0.01
    """Thickness of the carcass and drawer walls."""
    drawer_bottom_z_m: float = 0.095
    """Height of the top drawer's underside above the table (the lower half is fixed)."""
    drawer_clearance_m: float = 0.003
    """Air between the drawer and the carcass on every side: they never rub."""
    drawer_density_kg_m3: float = 400.0
    handle_z_m: float = 0.155
    """Bar axis height above the table."""
    handle_standoff_m: float = 0.06
    """Bar axis distance in front of the drawer front: room for a finger behind it."""
    handle_half_length_m: float = 0.06
    handle_radius_m: float = 0.008
    frame_lift_m: float = 0.001
    """The chest floats this much above the table so it never collides with it."""
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float):
                check_positive(name, value)
        if not self.drawer_bottom_z_m < self.handle_z_m < self.height_m - self.wall_m:
            raise ValueError("the handle must be on the drawer's front, below the chest top")
        if self.handle_standoff_m <= 2.0 * self.handle_radius_m + 0.02:
            raise ValueError("handle_standoff_m leaves no room for a finger behind the bar")


@dataclass(frozen=True)
class DrawerOpeningConfig:
    """Chest placement and slide dynamics (world frame, robot base at origin).

    The chest's front is drawn within ``placement_half_range_m`` (6 cm) of
    ``nominal_xy_m`` in x and y, which keeps the handle at x 0.50..0.62 m, and a drawer
    pulled 0.2 m out within reach of a top-down Panda grasp.

    The slide's Coulomb friction (``frictionloss_n``) and viscous damping are chosen so
    that pulling the drawer takes ~15 N at the expert's speed: several Nm on the
    shoulder and elbow joints, far above the 0.1-0.5 Nm noise and bias of the simulated
    ``tau_ext`` estimate (:mod:`gelloforce.control.follower.estimate_noise`), so a pull
    on a held handle and a pull on air differ clearly in the force signal.
    """

    geometry: ChestGeometry = field(default_factory=ChestGeometry)
    nominal_xy_m: tuple[float, float] = (0.62, 0.0)
    placement_half_range_m: float = 0.06
    slide_range_m: tuple[float, float] = (0.0, 0.25)
    frictionloss_n: float = 18.0
    damping_ns_per_m: float = 20.0
    friction_solref: tuple[float, float] = (0.002, 1.0)
    friction_solimp: tuple[float, float, float, float, float] = (0.999, 0.9999, 0.001, 0.5, 2.0)
    """A stiff friction constraint: with MuJoCo's soft default the drawer creeps at
    ~2 mm/s per N below the friction force instead of sticking."""
    success_opening_m: float = 0.15

    def __post_init__(self) -> None:
        check_range("slide_range_m", self.slide_range_m)
        for name in ("placement_half_range_m", "frictionloss_n", "damping_ns_per_m"):
            check_positive(name, getattr(self, name))
        if self.slide_range_m[0] != 0.0:
            raise ValueError("the slide range must start at 0 (drawer closed)")
        if not 0.0 < self.success_opening_m < self.slide_range_m[1]:
            raise ValueError(
                f"success_opening_m {self.success_opening_m} must lie inside the slide "
                f"range {self.slide_range_m}"
            )


class DrawerOpening(SimTask):
    """A chest whose top drawer slides on a prismatic joint with friction.

    The chest is a mocap body so ``reset`` moves it by writing ``data.mocap_pos``; the
    drawer's slide is an ordinary joint below it. Success: the drawer is open by at
    least ``success_opening_m`` (0.15 m, the real task's 15 cm); the gripper's state
    does not matter. The real robot's hand-scored variant is
    :class:`gelloforce.sim.tasks.real_tasks.RealDrawerOpening` (same name, same rule).
    """

    name: ClassVar[str] = "drawer_opening"
    description: ClassVar[str] = "Grasp the drawer's handle and pull the drawer open."
    success_criterion: ClassVar[str] = "The drawer is opened by at least 15 cm."

    def __init__(self, config: DrawerOpeningConfig | None = None) -> None:
        super().__init__()
        self.config = config or DrawerOpeningConfig()

    # --- build ------------------------------------------------------------------------

    def build(self, spec: mujoco.MjSpec, table_top_z: float) -> None:
        self._remember_table(table_top_z)
        harden_friction(spec)  # the handle is held in a two-finger pinch; see _mjutil
        cfg, geo = self.config, self.config.geometry
        chest = spec.worldbody.add_body(
            name=self._part("chest"),
            pos=[cfg.nominal_xy_m[0], cfg.nominal_xy_m[1], table_top_z],
            mocap=True,
        )
        self._add_carcass(chest, geo)
        drawer = chest.add_body(name=self._part("drawer"))
        drawer.add_joint(
            name=self._part("slide"),
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[-1.0, 0.0, 0.0],  # positive: out of the chest, toward the robot
            range=list(cfg.slide_range_m),
            damping=cfg.damping_ns_per_m,
            frictionloss=cfg.frictionloss_n,
            solref_friction=list(cfg.friction_solref),
            solimp_friction=list(cfg.friction_solimp),
            armature=0.01,
        )
        self._add_drawer(drawer, geo)
        self._add_handle(drawer, geo)

    def _add_carcass(self, chest: mujoco.MjsBody, geo: ChestGeometry) -> None:
        """Top, sides, back and the fixed lower front; the top drawer fills the rest."""
        w, d, h, t = geo.half_width_m, geo.depth_m, geo.height_m, geo.wall_m
        lift = geo.frame_lift_m
        box, wood = mujoco.mjtGeom.mjGEOM_BOX, [0.45, 0.3, 0.18, 1.0]
        walls = {
            "top": ([0.5 * d, w, 0.5 * t], [0.5 * d, 0.0, h - 0.5 * t]),
            "side_left": ([0.5 * d, 0.5 * t, 0.5 * (h - lift)], [0.5 * d, w - 0.5 * t, 0.0]),
            "side_right": ([0.5 * d, 0.5 * t, 0.5 * (h - lift)], [0.5 * d, -w + 0.5 * t, 0.0]),
            "back": ([0.5 * t, w, 0.5 * (h - lift)], [d - 0.5 * t, 0.0, 0.0]),
            "lower_front": (
                [0.5 * d, w, 0.5 * (geo.drawer_bottom_z_m - lift)],
                [0.5 * d, 0.0, 0.0],
            ),
        }
        for part, (size, pos) in walls.items():
            if part != "top":  # posts stand on the lifted floor line
                pos = [pos[0], pos[1], lift + size[2]]
            chest.add_geom(name=self._part(part), type=box, size=size, pos=pos, rgba=wood)

    def _add_drawer(self, drawer: mujoco.MjsBody, geo: ChestGeometry) -> None:
        """An open tray: front panel, floor, sides and back, clear of the carcass."""
        c, t = geo.drawer_clearance_m, geo.wall_m
        z0 = geo.drawer_bottom_z_m + c
        z1 = geo.height_m - t - c
        half_w = geo.half_width_m - t - c
        depth = geo.depth_m - t - 2.0 * c
        half_h = 0.5 * (z1 - z0)
        zc = 0.5 * (z0 + z1)
        box = mujoco.mjtGeom.mjGEOM_BOX
        panels = {
            "front": ([0.5 * t, half_w, half_h], [0.5 * t, 0.0, zc]),
            "floor": ([0.5 * depth, half_w, 0.5 * t], [0.5 * depth, 0.0, z0 + 0.5 * t]),
            "tray_left": ([0.5 * depth, 0.5 * t, half_h], [0.5 * depth, half_w - 0.5 * t, zc]),
            "tray_right": ([0.5 * depth, 0.5 * t, half_h], [0.5 * depth, -half_w + 0.5 * t, zc]),
            "tray_back": ([0.5 * t, half_w, half_h], [depth - 0.5 * t, 0.0, zc]),
        }
        for part, (size, pos) in panels.items():
            drawer.add_geom(
                name=self._part(part),
                type=box,
                size=size,
                pos=pos,
                density=geo.drawer_density_kg_m3,
                rgba=[0.62, 0.45, 0.28, 1.0],
            )

    def _add_handle(self, drawer: mujoco.MjsBody, geo: ChestGeometry) -> None:
        """The bar and its two posts, on the drawer body (they slide with it)."""
        x_bar, z, r = -geo.handle_standoff_m, geo.handle_z_m, geo.handle_radius_m
        half = geo.handle_half_length_m
        metal = [0.8, 0.8, 0.82, 1.0]
        drawer.add_geom(
            name=self._part("handle"),
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[x_bar, -half, z, x_bar, half, z],
            size=[r, 0.0, 0.0],
            density=geo.drawer_density_kg_m3,
            condim=4,
            friction=list(geo.friction),
            rgba=metal,
        )
        for part, y in (("post_left", half - r), ("post_right", -half + r)):
            drawer.add_geom(
                name=self._part(part),
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.5 * geo.handle_standoff_m, r, r],
                pos=[0.5 * x_bar, y, z],
                density=geo.drawer_density_kg_m3,
                rgba=metal,
            )
        drawer.add_site(name=self._part("handle_grasp"), pos=[x_bar, 0.0, z])

    # --- bind / reset -----------------------------------------------------------------

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        del data
        obj = mujoco.mjtObj
        chest = self._id(model, obj.mjOBJ_BODY, "chest")
        self._mocap = int(model.body_mocapid[chest])
        if self._mocap < 0:
            raise ValueError(f"{self._part('chest')} must be a mocap body")
        self._chest_body = chest
        self._drawer_body = self._id(model, obj.mjOBJ_BODY, "drawer")
        slide = self._id(model, obj.mjOBJ_JOINT, "slide")
        self._slide_joint = slide
        self._slide_q, self._slide_v = int(model.jnt_qposadr[slide]), int(model.jnt_dofadr[slide])
        self._grasp_site = self._id(model, obj.mjOBJ_SITE, "handle_grasp")
        self._bound_model = model

    @property
    def slide_dof(self) -> int:
        """The slide's index in ``qvel``/``qfrc_applied`` (for tests that drive it)."""
        if self._bound_model is None:
            raise TaskNotBoundError(f"task {self.name!r}: call bind(model, data) first")
        return self._slide_v

    def sample_xy(self, seed: int) -> np.ndarray:
        """The chest front's (x, y) in m for an episode seed; pure, no model needed."""
        rng = np.random.default_rng(check_seed(seed))
        half = self.config.placement_half_range_m
        return np.asarray(self.config.nominal_xy_m) + rng.uniform(-half, half, size=2)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, seed: int) -> None:
        self._check_model(model)
        self.place_chest(model, data, self.sample_xy(seed))

    def place_chest(
        self, model: mujoco.MjModel, data: mujoco.MjData, xy_m: np.ndarray, opening_m: float = 0.0
    ) -> None:
        """Set the chest's position and the drawer's opening by hand, at rest, and run
        ``mj_forward``."""
        self._check_model(model)
        data.mocap_pos[self._mocap] = [float(xy_m[0]), float(xy_m[1]), self.table_top_z]
        data.mocap_quat[self._mocap] = [1.0, 0.0, 0.0, 0.0]
        data.qpos[self._slide_q] = opening_m
        data.qvel[self._slide_v] = 0.0
        data.qacc_warmstart[self._slide_v] = 0.0
        mujoco.mj_forward(model, data)

    # --- queries ----------------------------------------------------------------------

    def opening_m(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        """How far the drawer is out of the chest (m, 0 = closed)."""
        self._check_model(model)
        return float(data.qpos[self._slide_q])

    def success(
        self, model: mujoco.MjModel, data: mujoco.MjData, gripper_open: bool | None = None
    ) -> bool:
        """Drawer open by ``success_opening_m`` or more; ``gripper_open`` is ignored."""
        del gripper_open
        return self.opening_m(model, data) >= self.config.success_opening_m

    def metrics(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        opening = self.opening_m(model, data)
        return {
            "opening_m": opening,
            "open_fraction": min(opening / self.config.success_opening_m, 1.0),
        }

    def describe_failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        """Why an episode that ended here failed, in words for a report."""
        opening = self.opening_m(model, data)
        goal = self.config.success_opening_m
        if opening >= goal:
            return "not a failure: the drawer is open"
        if opening < 0.01:
            return "the drawer never moved: the handle was not held (missed or slipped grasp)"
        return f"the drawer stopped at {100 * opening:.1f} cm of the {100 * goal:.0f} cm needed"

    env_state_names: ClassVar[tuple[str, ...]] = (
        "chest_x_m",
        "chest_y_m",
        "opening_m",
        "handle_x_m",
        "handle_y_m",
        "handle_z_m",
    )

    def env_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Chest front position (world, m), drawer opening, handle grasp point (world)."""
        opening = self.opening_m(model, data)
        chest = data.xpos[self._chest_body]
        return np.array([chest[0], chest[1], opening, *data.site_xpos[self._grasp_site]])

    def targets(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Keys: ``handle_pos`` (grasp point on the bar's middle), ``handle_axis`` (unit,
        along the bar), ``pull_dir`` (unit, how the handle moves when the drawer opens),
        ``chest_pos``, ``opening_m``, ``success_opening_m``, ``max_opening_m``."""
        opening = self.opening_m(model, data)
        rot = data.xmat[self._chest_body].reshape(3, 3)
        return {
            "handle_pos": data.site_xpos[self._grasp_site].copy(),
            "handle_axis": rot[:, 1].copy(),
            "pull_dir": data.xaxis[self._slide_joint].copy(),
            "chest_pos": data.xpos[self._chest_body].copy(),
            "opening_m": np.array(opening),
            "success_opening_m": np.array(self.config.success_opening_m),
            "max_opening_m": np.array(self.config.slide_range_m[1]),
        }
