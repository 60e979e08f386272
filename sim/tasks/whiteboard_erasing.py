"""Whiteboard Erasing: wipe a marker drawing off a board with an eraser held by the robot.

The paper's second real task, simulated. Its failure mode is the point: while the
eraser is on the mark it hides the mark from the scene and the wrist cameras alike, so
whether a pass pressed hard enough to erase anything is not something a camera can see
until the eraser has gone; the contact force (``tau_ext``) tells at once.

How the ink works: the board's centre region is a grid of 1.5 cm ink cells, thin boxes
that never collide (they are paint). After every physics step
(:meth:`WhiteboardErasing.after_physics_step`) the eraser's felt face, if it presses on
the board with more than ``erase_force_n`` along the board's normal, rubs the inked
cells under its footprint by the distance it slid; a cell rubbed ``rub_to_erase_m``
is erased. Pressing without sliding erases nothing, nor does sliding on air or a light
touch. An erased cell is an alpha of 0 in ``model.geom_rgba`` (so every render shows
it gone) and a flag in the task (so success and state never depend on rendering).

The eraser is already in the gripper: ``build`` attaches it rigidly to the hand's TCP
body (``holder_body``), felt face down along the approach axis. The gripper's fingers
do not hold it; opening them drops nothing. It is light (40 g) so the follower's
estimator, whose model has no eraser, reads its weight as 0.1-0.2 Nm of load on the shoulder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np

from gelloforce.sim.tasks._mjutil import check_positive, check_range
from gelloforce.sim.tasks.base import SimTask, TaskNotBoundError, check_seed
from gelloforce.sim.tasks.ink_marks import cell_centres_m, draw_mark

INK_RGBA = (0.1, 0.2, 0.75, 1.0)
"""Blue marker: dark on the white board at the policy's small input size."""


@dataclass(frozen=True)
class BoardGeometry:
    """The board and its ink grid (lengths in m, in the board frame B).

    B has its origin on the table top under the board's middle, z up. The ink grid is
    ``grid_shape`` cells of ``cell_m`` centred on the board's top face.
    """

    half_size_m: tuple[float, float] = (0.15, 0.20)
    """Half extents along x_B (toward/away from the robot) and y_B."""
    thickness_m: float = 0.012
    lift_m: float = 0.001
    """The board floats this much above the table so it never collides with it."""
    grid_shape: tuple[int, int] = (8, 10)
    cell_m: float = 0.015
    ink_thickness_m: float = 0.0003
    friction: tuple[float, float, float] = (0.4, 0.005, 0.0001)
    """Felt on a whiteboard: sliding friction ~0.4 (MuJoCo takes the larger of the two
    geoms' coefficients)."""

    def __post_init__(self) -> None:
        for name in ("thickness_m", "lift_m", "cell_m", "ink_thickness_m"):
            check_positive(name, getattr(self, name))
        for half, cells in zip(self.half_size_m, self.grid_shape, strict=True):
            check_positive("half_size_m", half)
            if cells < 1 or cells * self.cell_m > 2.0 * half:
                raise ValueError(f"grid {self.grid_shape} x {self.cell_m} m is off the board")

    @property
    def top_z_m(self) -> float:
        """Height of the board's writing surface above the table."""
        return self.lift_m + self.thickness_m


@dataclass(frozen=True)
class EraserGeometry:
    """The eraser, in the frame of the body holding it (the TCP: z along the approach).

    A handle between the fingertips, a wooden back and a felt face below them; the face
    is ``face_offset_m`` past the TCP, so the fingertips stay clear of the board.
    """

    face_half_m: tuple[float, float] = (0.02, 0.065)
    """Felt footprint half extents along the holder's x and y: 4 x 13 cm, a slim board
    eraser, its long side across the fingers' closing axis. 4 cm wide so the wrist camera
    (behind the fingers) looks past it at the board's middle from the home pose; at 5 cm
    the eraser hid the mark from it there."""
    felt_half_thickness_m: float = 0.003
    back_half_thickness_m: float = 0.008
    handle_half_m: tuple[float, float] = (0.02, 0.015)
    """The handle's half extents (x, y); it is 3 cm thick where the fingers hold it."""
    handle_top_m: float = -0.035
    """Where the handle starts, along the holder's z (negative: above the TCP)."""
    face_offset_m: float = 0.035
    mass_kg: float = 0.04
    contype: int = 2
    conaffinity: int = 1
    """The robot's collision classes (``sim.panda_scene.ROBOT_CONTYPE``/``ROBOT_CONAFFINITY``):
    the eraser touches the world, never the robot's own links and fingers."""

    def __post_init__(self) -> None:
        for name in ("felt_half_thickness_m", "back_half_thickness_m", "mass_kg"):
            check_positive(name, getattr(self, name))
        for half in (*self.face_half_m, *self.handle_half_m):
            check_positive("eraser half extent", half)
        back_top = self.face_offset_m - 2.0 * (
            self.felt_half_thickness_m + self.back_half_thickness_m
        )
        if not self.handle_top_m < back_top:
            raise ValueError("the handle must start above the eraser's back")

    @property
    def grip_width_m(self) -> float:
        """How wide the fingers must be to rest on the handle."""
        return 2.0 * self.handle_half_m[1]


@dataclass(frozen=True)
class WhiteboardErasingConfig:
    """Board placement, marks, erasing physics and the success rule (world frame).

    The board's middle is drawn within ``placement_half_range_m`` of ``nominal_xy_m``:
    the mark stays at x 0.46..0.58 m, where the wrist camera looks from the home pose
    and a top-down Panda presses comfortably.

    ``erase_force_n`` (3 N) is clearly above what the ``tau_ext`` estimate cannot tell
    from nothing: at the board's distance 3 N along z is ~1.5 Nm on the shoulder and
    elbow joints, against the estimate's 0.1-0.5 Nm noise and bias
    (``control/follower/estimate_noise.py``), so "pressing enough" is a thing a policy
    can feel; an eraser resting on the board with its own weight (0.4 N) erases nothing.
    """

    board: BoardGeometry = field(default_factory=BoardGeometry)
    eraser: EraserGeometry = field(default_factory=EraserGeometry)
    holder_body: str = "panda_hand_tcp"
    """The body the eraser is fixed to (the Panda's TCP; a test's probe in a bare scene)."""
    nominal_xy_m: tuple[float, float] = (0.52, 0.0)
    placement_half_range_m: float = 0.04
    erase_force_n: float = 3.0
    rub_to_erase_m: float = 0.01
    """How far the felt must slide over a cell, pressing, to erase it."""
    press_filter_s: float = 0.03
    """Time constant of the low-pass on the felt's normal force that the threshold sees.
    MuJoCo's contact force on a sliding box flickers step to step (a 2.4 N press reads
    0 N in a quarter of the steps and up to 3.3 N in others); ink goes by the mean
    pressure over a few ms, as a felt's compliance averages it."""
    min_mark_cells: int = 16
    success_fraction: float = 0.5
    """Success when more than this share of the mark's cells is erased."""
    board_yaw_range_rad: tuple[float, float] = (0.0, 0.0)
    """No yaw by default: the expert wipes along x (a tilted board is a later variant)."""

    def __post_init__(self) -> None:
        for name in ("placement_half_range_m", "erase_force_n", "rub_to_erase_m", "press_filter_s"):
            check_positive(name, getattr(self, name))
        check_range("board_yaw_range_rad", self.board_yaw_range_rad)
        if not 0.0 < self.success_fraction < 1.0:
            raise ValueError(f"success_fraction must be in (0, 1), got {self.success_fraction}")
        if self.min_mark_cells < 1:
            raise ValueError("min_mark_cells must be >= 1")


class WhiteboardErasing(SimTask):
    """A whiteboard (mocap body) with an ink grid, and an eraser fixed to the hand.

    Success: more than half of the mark's cells erased; the gripper's state does not
    matter. The real robot's hand-scored variant is
    :class:`gelloforce.sim.tasks.real_tasks.RealWhiteboardErasing` (same name, same rule).
    """

    name: ClassVar[str] = "whiteboard_erasing"
    description: ClassVar[str] = (
        "Wipe the marker drawing off the whiteboard with the eraser in the gripper."
    )
    success_criterion: ClassVar[str] = "More than half of the mark is erased."
    steps_with_physics: ClassVar[bool] = True

    def __init__(self, config: WhiteboardErasingConfig | None = None) -> None:
        super().__init__()
        self.config = config or WhiteboardErasingConfig()
        shape = self.config.board.grid_shape
        self.mark = np.zeros(shape, dtype=bool)
        """Cells the episode's mark inked (fixed for the episode)."""
        self.erased = np.zeros(shape, dtype=bool)
        """Inked cells wiped off so far."""
        self.mark_kind = ""
        self.max_press_n = 0.0
        """Largest (low-passed) normal force of the felt on the board this episode (N)."""
        self.pressing_n = 0.0
        """The felt's normal force on the board, low-passed (``press_filter_s``), in N."""
        self._rub_m = np.zeros(shape)
        self._local_cells = np.zeros((*shape, 3))

    # --- build ------------------------------------------------------------------------

    def build(self, spec: mujoco.MjSpec, table_top_z: float) -> None:
        self._remember_table(table_top_z)
        cfg, geo = self.config, self.config.board
        board = spec.worldbody.add_body(
            name=self._part("board"),
            pos=[cfg.nominal_xy_m[0], cfg.nominal_xy_m[1], table_top_z],
            mocap=True,
        )
        hx, hy = geo.half_size_m
        board.add_geom(
            name=self._part("surface"),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[hx, hy, 0.5 * geo.thickness_m],
            pos=[0.0, 0.0, geo.lift_m + 0.5 * geo.thickness_m],
            friction=list(geo.friction),
            rgba=[0.96, 0.96, 0.96, 1.0],
        )
        self._add_frame(board, geo)
        self._add_ink(board, geo)
        try:
            holder = spec.body(cfg.holder_body)
        except Exception:  # mujoco raises a plain error for a missing name
            holder = None
        if holder is None:
            raise ValueError(
                f"task {self.name!r}: no body {cfg.holder_body!r} to attach the eraser to"
            )
        self._add_eraser(holder, cfg.eraser)

    def _add_frame(self, board: mujoco.MjsBody, geo: BoardGeometry) -> None:
        """A thin grey rim (visual only): the board's edge stands out on the table."""
        hx, hy = geo.half_size_m
        z = geo.top_z_m + 0.001
        rim = 0.008
        for part, size, pos in (
            ("rim_near", [rim, hy, 0.002], [-hx + rim, 0.0, z]),
            ("rim_far", [rim, hy, 0.002], [hx - rim, 0.0, z]),
            ("rim_left", [hx, rim, 0.002], [0.0, hy - rim, z]),
            ("rim_right", [hx, rim, 0.002], [0.0, -hy + rim, z]),
        ):
            board.add_geom(
                name=self._part(part),
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=size,
                pos=pos,
                contype=0,
                conaffinity=0,
                rgba=[0.55, 0.56, 0.6, 1.0],
            )

    def _add_ink(self, board: mujoco.MjsBody, geo: BoardGeometry) -> None:
        """One thin, non-colliding box per cell on the top face; ``reset`` inks some."""
        centres = cell_centres_m(geo.grid_shape, geo.cell_m)
        half = 0.5 * geo.cell_m
        z = geo.top_z_m + 0.5 * geo.ink_thickness_m
        nx, ny = geo.grid_shape
        for i in range(nx):
            for j in range(ny):
                x, y = centres[i, j]
                board.add_geom(
                    name=self._part(f"ink_{i}_{j}"),
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[half, half, 0.5 * geo.ink_thickness_m],
                    pos=[float(x), float(y), z],
                    contype=0,
                    conaffinity=0,
                    mass=0.0,
                    rgba=[*INK_RGBA[:3], 0.0],
                )

    def _add_eraser(self, holder: mujoco.MjsBody, geo: EraserGeometry) -> None:
        """Handle, back and felt as one body fixed to ``holder`` (mass split by volume)."""
        eraser = holder.add_body(name=self._part("eraser"))
        fx, fy = geo.face_half_m
        felt_z = geo.face_offset_m - geo.felt_half_thickness_m
        back_z = felt_z - geo.felt_half_thickness_m - geo.back_half_thickness_m
        back_top = back_z - geo.back_half_thickness_m
        handle_half_z = 0.5 * (back_top - geo.handle_top_m)
        parts = {
            "felt": ([fx, fy, geo.felt_half_thickness_m], felt_z, [0.25, 0.25, 0.28, 1.0]),
            "eraser_back": ([fx, fy, geo.back_half_thickness_m], back_z, [0.7, 0.5, 0.3, 1.0]),
            "eraser_handle": (
                [*geo.handle_half_m, handle_half_z],
                geo.handle_top_m + handle_half_z,
                [0.15, 0.35, 0.6, 1.0],
            ),
        }
        volumes = {k: float(np.prod(size)) for k, (size, _z, _c) in parts.items()}
        total = sum(volumes.values())
        for part, (size, z, rgba) in parts.items():
            eraser.add_geom(
                name=self._part(part),
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=size,
                pos=[0.0, 0.0, z],
                mass=geo.mass_kg * volumes[part] / total,
                contype=geo.contype,
                conaffinity=geo.conaffinity,
                friction=list(self.config.board.friction),
                rgba=rgba,
            )

    # --- bind / reset -----------------------------------------------------------------

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        del data
        obj = mujoco.mjtObj
        board = self._id(model, obj.mjOBJ_BODY, "board")
        self._mocap = int(model.body_mocapid[board])
        if self._mocap < 0:
            raise ValueError(f"{self._part('board')} must be a mocap body")
        self._board_body = board
        self._surface = self._id(model, obj.mjOBJ_GEOM, "surface")
        self._felt = self._id(model, obj.mjOBJ_GEOM, "felt")
        self._eraser_body = self._id(model, obj.mjOBJ_BODY, "eraser")
        nx, ny = self.config.board.grid_shape
        self._ink_geoms = np.array(
            [
                [self._id(model, obj.mjOBJ_GEOM, f"ink_{i}_{j}") for j in range(ny)]
                for i in range(nx)
            ]
        )
        self._local_cells = np.asarray(model.geom_pos[self._ink_geoms], dtype=float).copy()
        self._timestep_s = float(model.opt.timestep)
        self._filter_gain = min(1.0, self._timestep_s / self.config.press_filter_s)
        self._force = np.zeros(6)
        self._velocity = np.zeros(6)
        self._bound_model = model

    def sample_layout(self, seed: int) -> tuple[np.ndarray, float, str, np.ndarray]:
        """(board middle x, y in m; yaw in rad; mark kind; inked cells) for a seed; pure."""
        cfg = self.config
        rng = np.random.default_rng(check_seed(seed))
        half = cfg.placement_half_range_m
        xy = np.asarray(cfg.nominal_xy_m) + rng.uniform(-half, half, size=2)
        yaw = float(rng.uniform(*cfg.board_yaw_range_rad))
        kind, mark = draw_mark(rng, cfg.board.grid_shape, cfg.board.cell_m, cfg.min_mark_cells)
        return xy, yaw, kind, mark

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, seed: int) -> None:
        """Place the board and ink the seed's mark (``model.geom_rgba``, no recompiling)."""
        self._check_model(model)
        xy, yaw, kind, mark = self.sample_layout(seed)
        self.place_board(model, data, xy, mark, yaw_rad=yaw, kind=kind)

    def place_board(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        xy_m: np.ndarray,
        mark: np.ndarray,
        yaw_rad: float = 0.0,
        kind: str = "custom",
    ) -> None:
        """Put the board at ``xy_m`` with ``mark`` freshly inked (nothing erased), and run
        ``mj_forward``. Besides ``data`` this writes the ink geoms' alpha in
        ``model.geom_rgba``: the one thing a reset changes in the model, never its
        structure, so a viewer or renderer keeps its geometry."""
        self._check_model(model)
        mark = np.asarray(mark, dtype=bool)
        if mark.shape != self.config.board.grid_shape:
            raise ValueError(f"mark must be {self.config.board.grid_shape}, got {mark.shape}")
        data.mocap_pos[self._mocap] = [float(xy_m[0]), float(xy_m[1]), self.table_top_z]
        half = 0.5 * yaw_rad
        data.mocap_quat[self._mocap] = [np.cos(half), 0.0, 0.0, np.sin(half)]
        self.mark = mark.copy()
        self.mark_kind = kind
        self.erased = np.zeros_like(mark)
        self._rub_m = np.zeros(mark.shape)
        self.max_press_n = 0.0
        self.pressing_n = 0.0
        model.geom_rgba[self._ink_geoms, 3] = mark.astype(float)
        mujoco.mj_forward(model, data)

    # --- erasing ----------------------------------------------------------------------

    def press_n(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        """Normal force of the felt on the board in the current contacts (N, >= 0).

        The force on the felt, in world axes, along the board's normal: summing each
        contact's own normal component would over-count while sliding, when box-box
        contacts at the felt's edge get tilted normals (by ~35 % at 2 N in a test).
        Runs at 1 kHz, so it works on Python floats: numpy's per-call cost on arrays of
        a few contacts was ten times MuJoCo's whole step.
        """
        ncon = int(data.ncon)
        if ncon == 0:
            return 0.0
        felt, board = self._felt, self._surface
        pairs = data.contact.geom[:ncon].tolist()
        frames: list[list[float]] | None = None
        nx, ny, nz = data.xmat[self._board_body][2::3].tolist()  # the board's z axis
        along = 0.0
        force = self._force
        for k, (g1, g2) in enumerate(pairs):
            # The contact normal points from geom 1 to geom 2; the force acts on geom 2.
            if g1 == board and g2 == felt:
                sign = 1.0
            elif g1 == felt and g2 == board:
                sign = -1.0
            else:
                continue
            if frames is None:
                frames = data.contact.frame[:ncon].tolist()
            mujoco.mj_contactForce(model, data, k, force)
            f = frames[k]  # rows: normal, tangent 1, tangent 2
            fn, ft1, ft2 = float(force[0]), float(force[1]), float(force[2])
            along += sign * (
                fn * (f[0] * nx + f[1] * ny + f[2] * nz)
                + ft1 * (f[3] * nx + f[4] * ny + f[5] * nz)
                + ft2 * (f[6] * nx + f[7] * ny + f[8] * nz)
            )
        return max(along, 0.0)

    def after_physics_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Rub the inked cells under the felt by the distance it slid, if it pressed
        harder than ``erase_force_n`` (low-passed); erase the cells rubbed
        ``rub_to_erase_m``."""
        force = self.press_n(model, data)
        if force <= 0.0 and self.pressing_n < 1e-3:
            self.pressing_n = 0.0
            return
        self.pressing_n += self._filter_gain * (force - self.pressing_n)
        if self.pressing_n > self.max_press_n:
            self.max_press_n = self.pressing_n
        if self.pressing_n < self.config.erase_force_n:
            return
        nx, ny, nz = data.xmat[self._board_body][2::3].tolist()
        mujoco.mj_objectVelocity(
            model, data, mujoco.mjtObj.mjOBJ_GEOM, self._felt, self._velocity, 0
        )
        vx, vy, vz = self._velocity[3:].tolist()
        vn = vx * nx + vy * ny + vz * nz
        slid_m = ((vx - vn * nx) ** 2 + (vy - vn * ny) ** 2 + (vz - vn * nz) ** 2) ** 0.5
        slid_m *= self._timestep_s
        if slid_m <= 0.0:
            return
        under = self._under_felt(data) & self.mark & ~self.erased
        if not under.any():
            return
        self._rub_m[under] += slid_m
        done = under & (self._rub_m >= self.config.rub_to_erase_m)
        if done.any():
            self.erased |= done
            model.geom_rgba[self._ink_geoms[done], 3] = 0.0

    def cells_under_felt(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """(nx, ny) bool: cells whose centre lies inside the felt's footprint (seen along
        the felt's own normal; whether it touches is :meth:`press_n`'s business)."""
        self._check_model(model)
        return self._under_felt(data)

    def _under_felt(self, data: mujoco.MjData) -> np.ndarray:
        board = data.xmat[self._board_body].reshape(3, 3)
        cells = data.xpos[self._board_body] + self._local_cells @ board.T
        rel = cells - data.geom_xpos[self._felt]
        rot = data.geom_xmat[self._felt]
        fx, fy = self.config.eraser.face_half_m
        # The felt's own x and y axes are the first two columns of its rotation.
        inside: np.ndarray = (np.abs(rel @ rot[0::3]) <= fx) & (np.abs(rel @ rot[1::3]) <= fy)
        return inside

    def cell_positions(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """(nx, ny, 3) world positions of the ink cells' centres."""
        self._check_model(model)
        rot = data.xmat[self._board_body].reshape(3, 3)
        world: np.ndarray = data.xpos[self._board_body] + self._local_cells @ rot.T
        return world

    # --- queries ----------------------------------------------------------------------

    def erased_fraction(self) -> float:
        """Share of the mark's cells erased (0..1)."""
        total = int(self.mark.sum())
        return float((self.erased & self.mark).sum()) / total if total else 1.0

    def success(
        self, model: mujoco.MjModel, data: mujoco.MjData, gripper_open: bool | None = None
    ) -> bool:
        """More than ``success_fraction`` of the mark erased; ``gripper_open`` is ignored."""
        del gripper_open
        self._check_model(model)
        return self.erased_fraction() > self.config.success_fraction

    def metrics(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        self._check_model(model)
        return {
            "erased_fraction": self.erased_fraction(),
            "mark_cells": float(self.mark.sum()),
            "max_press_n": self.max_press_n,
            "press_n": self.pressing_n,
        }

    def describe_failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        """Why an episode that ended here failed, in words for a report."""
        fraction = self.erased_fraction()
        if fraction > self.config.success_fraction:
            return "not a failure: most of the mark is erased"
        threshold = self.config.erase_force_n
        if self.max_press_n < threshold:
            touched = (
                "never touched the board"
                if self.max_press_n == 0.0
                else (f"never pressed harder than {self.max_press_n:.1f} N")
            )
            return (
                f"erased {100 * fraction:.0f} % of the mark; the eraser {touched} "
                f"({threshold:.0f} N erases)"
            )
        return (
            f"erased {100 * fraction:.0f} % of the mark (more than "
            f"{100 * self.config.success_fraction:.0f} % needed); the eraser pressed up to "
            f"{self.max_press_n:.1f} N but did not wipe over the rest"
        )

    def _centroid(
        self, cells: np.ndarray, model: mujoco.MjModel, data: mujoco.MjData
    ) -> np.ndarray:
        """World (x, y) of the middle of ``cells``; the board's middle when there are none."""
        if not cells.any():
            return np.asarray(data.xpos[self._board_body][:2], dtype=float).copy()
        centre: np.ndarray = self.cell_positions(model, data)[cells][:, :2].mean(axis=0)
        return centre

    env_state_names: ClassVar[tuple[str, ...]] = (
        "board_x_m",
        "board_y_m",
        "mark_x_m",
        "mark_y_m",
        "mark_extent_x_m",
        "mark_extent_y_m",
        "erased_fraction",
        "ink_left_x_m",
        "ink_left_y_m",
    )

    def env_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Board middle, the mark's middle and extent (world, m), the share erased, and the
        middle of the ink still there (the mark's middle once none is left)."""
        self._check_model(model)
        mark_xy = self._centroid(self.mark, model, data)
        left = self.mark & ~self.erased
        left_xy = self._centroid(left, model, data) if left.any() else mark_xy
        extent = self._extent(model, data)
        board = data.xpos[self._board_body]
        return np.array([board[0], board[1], *mark_xy, *extent, self.erased_fraction(), *left_xy])

    def _extent(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """World x and y spans of the mark's cells, edge to edge (m)."""
        if not self.mark.any():
            return np.zeros(2)
        xy = self.cell_positions(model, data)[self.mark][:, :2]
        span: np.ndarray = xy.max(axis=0) - xy.min(axis=0) + self.config.board.cell_m
        return span

    def _box_middle(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """World (x, y) of the middle of the mark's bounding box (its centroid may lie
        off it for a bent stroke; a wipe that covers the box covers the mark)."""
        if not self.mark.any():
            return np.asarray(data.xpos[self._board_body][:2], dtype=float).copy()
        xy = self.cell_positions(model, data)[self.mark][:, :2]
        middle: np.ndarray = 0.5 * (xy.max(axis=0) + xy.min(axis=0))
        return middle

    def targets(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Keys: ``board_pos`` (middle of the writing surface), ``board_normal`` (unit,
        up), ``board_x_axis`` (unit, along the board's x), ``mark_pos`` (middle of the
        mark on the surface), ``mark_extent_m`` (x, y spans of its bounding box, whose
        middle is ``mark_box_pos``), ``ink_left_pos`` (middle of
        the ink still there), ``erased_fraction``, ``eraser_face_offset_m`` (felt face
        past the holder's origin along its z), ``eraser_half_m`` (felt half extents),
        ``grip_width_m``, ``erase_force_n``, ``success_fraction``."""
        self._check_model(model)
        rot = data.xmat[self._board_body].reshape(3, 3)
        top = data.xpos[self._board_body] + self.config.board.top_z_m * rot[:, 2]
        state = self.env_state(model, data)
        names = self.env_state_names
        mark = np.array([state[names.index("mark_x_m")], state[names.index("mark_y_m")], top[2]])
        left = np.array(
            [state[names.index("ink_left_x_m")], state[names.index("ink_left_y_m")], top[2]]
        )
        eraser = self.config.eraser
        return {
            "board_pos": top.copy(),
            "board_normal": rot[:, 2].copy(),
            "board_x_axis": rot[:, 0].copy(),
            "mark_pos": mark,
            "mark_extent_m": self._extent(model, data),
            "mark_box_pos": np.array([*self._box_middle(model, data), top[2]]),
            "ink_left_pos": left,
            "erased_fraction": np.array(self.erased_fraction()),
            "eraser_face_offset_m": np.array(eraser.face_offset_m),
            "eraser_half_m": np.asarray(eraser.face_half_m, dtype=float),
            "grip_width_m": np.array(eraser.grip_width_m),
            "erase_force_n": np.array(self.config.erase_force_n),
            "success_fraction": np.array(self.config.success_fraction),
        }

    @property
    def felt_geom(self) -> int:
        """The felt face's geom id (for tests and measurements)."""
        if self._bound_model is None:
            raise TaskNotBoundError(f"task {self.name!r}: call bind(model, data) first")
        return self._felt
