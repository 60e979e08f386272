"""Viser scene of the rig, driven by telemetry at a fixed rate (>= 20 Hz).

Runs in the web process, never in the control process (viser#524: a busy Python loop
starves viser's thread). The MuJoCo model is rebuilt here from the same scene code the
simulated rig uses; each sample's full qpos (arm, fingers, task objects) goes through
``mj_kinematics`` and the body poses move the Viser frames. The leader is drawn as a
translucent ghost at its own joint angles. Telemetry is only *sampled* (the newest
sample wins), so a slow viewer never queues anything.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from gelloforce.app.web.viewer.geoms import geom_mesh
from gelloforce.app.web.viewer.ik import solve_ik
from gelloforce.app.web.viewer.login_gate import LoginGate, viewer_url
from gelloforce.app.web.viewer.replay import IDLE, Replay, ReplayBusyError
from gelloforce.control import messages as msg
from gelloforce.control.messages import Telemetry

if TYPE_CHECKING:
    from viser import FrameHandle, GuiUplotHandle, TransformControlsEvent, TransformControlsHandle

    from gelloforce.app.web.settings import Settings
    from gelloforce.app.web.state import AppState

log = logging.getLogger(__name__)

UPDATE_RATE_HZ = 30.0
PLOT_RATE_HZ = 5.0
PLOT_WINDOW_S = 10.0
GHOST_OPACITY = 0.3
ROBOT_BODY_PREFIX = "panda_"
ARM_DOF = 7
HAND_SITE = "tcp"
#: Where a browser's camera starts: in front of and beside the arm, about 2 m away,
#: looking at the workspace above the table (the world frame of ``sim.panda_scene``).
INITIAL_CAMERA_POSITION = (1.9, 1.2, 1.75)
INITIAL_CAMERA_LOOK_AT = (0.35, 0.0, 0.95)


def _rgb(rgba: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(255 * c) for c in rgba[:3])  # type: ignore[return-value]


class Viewer:
    """One Viser server showing one MuJoCo model; feed it samples with :meth:`on_sample`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        host: str,
        port: int,
        hand_target: Callable[[list[float], float], None] | None = None,
        gate: LoginGate | None = None,
    ) -> None:
        """``gate`` admits only clients with a live login (the web app always gives
        one); without it every client of ``port`` is served, as by viser itself."""
        import viser

        self.model = model
        self._data = mujoco.MjData(model)
        self._ghost_data = mujoco.MjData(model)
        self._ik_data = mujoco.MjData(model)
        self._hand_target = hand_target
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.gate = gate
        if gate is not None:
            try:
                gate.install(self.server)
            except Exception:
                self.server.stop()
                raise
            # A client that connected in the instant before the gate was installed
            # is dropped; it reconnects through the gate.
            self.server._websock_server.disconnect_all_clients()
        self.port = self.server.get_port()
        # Viser's default camera sits far out and shows the arm small: frame the robot
        # and its table the way an operator stands beside it (base at the origin).
        self.server.initial_camera.position = INITIAL_CAMERA_POSITION
        self.server.initial_camera.look_at = INITIAL_CAMERA_LOOK_AT
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        arm = [model.joint(f"panda_joint{i}") for i in range(1, ARM_DOF + 1)]
        self._arm_qpos = np.array([j.qposadr[0] for j in arm])
        self._arm_dof = np.array([j.dofadr[0] for j in arm])
        self._follower_frames = self._add_bodies("/follower", opacity=None, robot_only=False)
        self._ghost_frames = self._add_bodies(
            "/leader_ghost", opacity=GHOST_OPACITY, robot_only=True
        )
        self._latest: Telemetry | None = None
        self._replay: Replay | None = None
        self._replay_lock = threading.Lock()
        self._history: deque[tuple[float, list[float], list[float]]] = deque()
        self.frames_drawn = 0
        self._stop = threading.Event()
        self._handle = self._add_drag_handle() if hand_target is not None else None
        self._plots = self._add_plots()
        self._thread = threading.Thread(target=self._run, name="viewer", daemon=True)
        self._thread.start()

    # -- scene construction -----------------------------------------------------------------
    def _add_bodies(
        self, root: str, opacity: float | None, robot_only: bool
    ) -> dict[int, FrameHandle]:
        m = self.model
        frames: dict[int, FrameHandle] = {}
        for body in range(1, m.nbody):
            name = m.body(body).name or f"body{body}"
            if robot_only and not name.startswith(ROBOT_BODY_PREFIX):
                continue
            geoms = range(m.body_geomadr[body], m.body_geomadr[body] + m.body_geomnum[body])
            found = [(g, geom_mesh(m, g)) for g in geoms if m.geom_rgba[g][3] > 0]
            meshes = [(g, mesh) for g, mesh in found if mesh is not None]
            if not meshes:
                continue
            path = f"{root}/{name.replace('/', '_')}"
            frames[body] = self.server.scene.add_frame(path, show_axes=False)
            for g, (vertices, faces) in meshes:
                alpha = float(m.geom_rgba[g][3]) if opacity is None else opacity
                self.server.scene.add_mesh_simple(
                    f"{path}/geom{g}",
                    vertices,
                    faces,
                    color=_rgb(m.geom_rgba[g]) if opacity is None else (120, 170, 255),
                    opacity=None if alpha >= 1.0 else alpha,
                    position=tuple(m.geom_pos[g]),
                    wxyz=tuple(m.geom_quat[g]),
                )
        return frames

    def _add_drag_handle(self) -> TransformControlsHandle:
        from gelloforce.sim.panda_scene import set_home

        set_home(self.model, self._data)  # the rig starts at home; so do the handle and the IK
        mujoco.mj_kinematics(self.model, self._data)
        site = self.model.site(HAND_SITE).id
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self._data.site_xmat[site])
        handle = self.server.scene.add_transform_controls(
            "/operator_hand",
            scale=0.15,
            position=self._data.site_xpos[site].copy(),
            wxyz=quat,
        )
        self._ik_q = self._data.qpos[self._arm_qpos].copy()
        self._last_drag_s = 0.0
        self._dragging = False

        @handle.on_update
        def _(event: TransformControlsEvent) -> None:
            if getattr(event, "phase", None) == "end":
                self._dragging = False  # the next drag re-seeds from the hand's real target
                return
            self._drag(np.asarray(handle.position), np.asarray(handle.wxyz))

        return handle

    def _add_plots(self) -> dict[str, GuiUplotHandle]:
        from viser import uplot

        plots: dict[str, GuiUplotHandle] = {}
        # Collapsed by default: expanded, viser's GUI panel covers most of the arm. The
        # operator page draws the same two series at full width below the 3D view.
        with self.server.gui.add_folder("Torque plots", expand_by_default=False):
            for key, title, n in (
                ("tau", "tau_ext (Nm)", 7),
                ("current", "leader current (mA)", 8),
            ):
                data = tuple(np.zeros(1) for _ in range(n + 1))
                series = (uplot.Series(label="t (s)"),) + tuple(
                    uplot.Series(
                        label=f"j{i + 1}", stroke=f"hsl({int(360 * i / n)}, 70%, 45%)", width=1.5
                    )
                    for i in range(n)
                )
                plots[key] = self.server.gui.add_uplot(
                    data,
                    series,
                    title=title,
                    aspect=2.0,
                    # Seconds of loop time, not a date (uPlot's default reads x as Unix time).
                    scales={"x": uplot.Scale(time=False)},
                    axes=(uplot.Axis(label="t (s)"), uplot.Axis()),
                )
        return plots

    # -- inputs -----------------------------------------------------------------------------
    def on_sample(self, sample: Telemetry) -> None:
        """Called for every telemetry sample (on the event loop): keep the newest only."""
        self._latest = sample

    def url(self, host: str, session_hash: str | None) -> str:
        """The iframe URL for a browser of the login session ``session_hash`` (its pass
        in the websocket URL); without a gate or a session, Viser's plain page."""
        token = None
        if self.gate is not None and session_hash is not None:
            token = self.gate.passes.issue(session_hash)
        return viewer_url(host, self.port, token)

    def replay(self, path: Path, name: str | None = None, speed: float = 1.0) -> int:
        """Play an episode's follower and leader joints back at its own timestamps
        (``speed`` recorded seconds per second); returns its steps. Refused
        (:class:`ReplayBusyError`) while another plays."""
        replay = Replay.load(path, name or path.name, speed)
        with self._replay_lock:
            if self._replay is not None:
                raise ReplayBusyError(
                    f"the 3D view is replaying {self._replay.name}: stop that replay first"
                )
            self._replay = replay
        return replay.steps

    def stop_replay(self) -> bool:
        """End the replay now (the live view resumes); False when none was playing."""
        with self._replay_lock:
            playing, self._replay = self._replay is not None, None
        return playing

    def replay_status(self) -> dict[str, object]:
        """Name, step, time and duration of the replay playing, or ``{"playing": False}``."""
        replay = self._replay
        return dict(IDLE) if replay is None else replay.status()

    @property
    def replaying(self) -> str | None:
        """The name of the episode playing, or None."""
        replay = self._replay
        return None if replay is None else replay.name

    def _drag(self, pos: np.ndarray, wxyz: np.ndarray) -> None:
        now = time.monotonic()
        if self._hand_target is None or now - self._last_drag_s < 1.0 / UPDATE_RATE_HZ:
            return
        self._last_drag_s = now
        site = self.model.site(HAND_SITE).id
        latest = self._latest
        if latest is not None and latest.hand_target is not None and not self._dragging:
            # Start each drag from where the hand really is (a script may have moved it).
            self._ik_q = np.asarray(latest.hand_target[:ARM_DOF], dtype=float)
        self._dragging = True
        self._ik_q = solve_ik(
            self.model, self._ik_data, site, self._ik_q, pos, wxyz, self._arm_qpos, self._arm_dof
        )
        try:
            self._hand_target(self._ik_q.tolist(), 0.0)
        except Exception as exc:  # rig offline: the handle just does nothing
            log.debug("hand target not sent: %s", exc)

    # -- drawing ----------------------------------------------------------------------------
    def _pose(self, data: mujoco.MjData, frames: dict[int, FrameHandle]) -> None:
        for body, frame in frames.items():
            frame.position = data.xpos[body]
            frame.wxyz = data.xquat[body]

    def draw(
        self,
        q_follower: list[float],
        q_leader: list[float] | None = None,
        object_qpos: list[float] | None = None,
    ) -> None:
        """Move every frame: the whole scene's ``object_qpos`` when given (it holds the
        arm), else the arm at ``q_follower``; the ghost at ``q_leader``."""
        if object_qpos is not None and len(object_qpos) == self.model.nq:
            self._data.qpos[:] = object_qpos
        else:
            self._data.qpos[self._arm_qpos] = q_follower[:ARM_DOF]
        mujoco.mj_kinematics(self.model, self._data)
        if q_leader is not None:
            self._ghost_data.qpos[:] = self._data.qpos
            self._ghost_data.qpos[self._arm_qpos] = q_leader[:ARM_DOF]
            mujoco.mj_kinematics(self.model, self._ghost_data)
        with self.server.atomic():
            self._pose(self._data, self._follower_frames)
            self._pose(self._ghost_data, self._ghost_frames)
        self.frames_drawn += 1

    def _plot(self, sample: Telemetry) -> None:
        t = sample.t_s
        self._history.append((t, list(sample.tau_ext), list(sample.leader_goal_current_ma)))
        while self._history and self._history[0][0] < t - PLOT_WINDOW_S:
            self._history.popleft()

    def _flush_plots(self) -> None:
        if len(self._history) < 2:
            return
        ts = np.array([h[0] for h in self._history])
        tau = np.array([h[1] for h in self._history]).T
        cur = np.array([h[2] for h in self._history]).T
        self._plots["tau"].data = (ts, *tau)
        self._plots["current"].data = (ts, *cur)

    def _run(self) -> None:
        period_s = 1.0 / UPDATE_RATE_HZ
        next_plot = 0.0
        while not self._stop.wait(period_s):
            try:
                replay = self._replay
                if replay is not None:
                    frame = replay.frame()
                    if frame is not None:
                        self.draw(*frame)
                        continue
                    with self._replay_lock:  # its last frame is past: back to live
                        if self._replay is replay:
                            self._replay = None
                sample = self._latest
                if sample is None:
                    continue
                self.draw(sample.q_follower, sample.q_leader, sample.object_qpos)
                self._plot(sample)
                if time.monotonic() >= next_plot:
                    self._flush_plots()
                    next_plot = time.monotonic() + 1.0 / PLOT_RATE_HZ
            except Exception:
                log.exception("viewer update failed")

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.server.stop()


def build_scene_model(task: str | None) -> mujoco.MjModel:
    """The simulated rig's MuJoCo model (Panda workcell + the task's bodies)."""
    from gelloforce.sim.panda_scene import TABLE_TOP_Z, build_panda_model
    from gelloforce.sim.tasks import make_task

    if not task:
        return build_panda_model()
    task_obj = make_task(task)
    if not getattr(task_obj, "simulated", True) or not hasattr(task_obj, "build"):
        return build_panda_model()
    return build_panda_model((lambda spec: task_obj.build(spec, TABLE_TOP_Z),))


def start_viewer(state: AppState, settings: Settings) -> Viewer | None:
    """Build the model and start Viser; a failure leaves the app running without a 3D view."""
    from gelloforce.app.web.security.sessions import session_hash_live
    from gelloforce.app.web.step_lock import StudyStepLock
    from gelloforce.app.web.viewer.login_gate import ViewerPasses

    step_lock = StudyStepLock(state.sessions)

    def is_live(session_hash: str) -> bool:
        with state.sessions() as db:
            return session_hash_live(db, session_hash)

    try:
        model = build_scene_model(settings.control_task)

        def hand_target(q_rad: list[float], gripper: float) -> None:
            # During a study step nobody moves the rig from the 3D view, logged in or
            # not (the API refuses the same changes then).
            step = step_lock.active()
            if step is not None:
                raise PermissionError(f"the rig is the study's during {step}")
            state.rig.call(
                msg.SetHandTarget(q_rad=[float(q) for q in q_rad], gripper=float(gripper))
            )

        viewer = Viewer(
            model,
            settings.host,
            settings.viser_port,
            hand_target=hand_target,
            gate=LoginGate(ViewerPasses(is_live)),
        )
    except Exception:
        log.exception("3D viewer not started")
        return None
    state.hub.add_listener(viewer.on_sample)
    return viewer
