"""Camera images of a MuJoCo scene from a snapshot, on a thread other than the physics'.

The recorder's writer thread (``control/recording_worker.py``) makes the images of a
tick some time after the tick, while the loop goes on stepping the physics. Rendering
from the live ``MjData`` there would race the physics and show a later state. Instead
the tick copies the scene's poses and colours (:meth:`SceneFrames.snapshot`: ``qpos``,
mocap poses, ``geom_rgba``, a few kilobytes), and the rendering thread writes them into
its own ``MjModel``/``MjData`` copies, recomputes the kinematics and renders those. The
images are those of the tick (``tests/control/test_recorder_writer.py`` checks pixel equality
with rendering in the tick).

Each rendering thread keeps its own copies and its own offscreen renderers, because a GL
context is current on one thread only; :meth:`SceneFrames.release_thread` frees them.
"""

from __future__ import annotations

import copy
import threading
from dataclasses import dataclass

import mujoco
import numpy as np

from gelloforce.control.follower.base import FollowerError
from gelloforce.sim.panda_scene import MAX_RENDER_SIZE


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer of the size asked for, without shadows and reflections.

    Raises:
        FollowerError: no GL context can be made (MUJOCO_GL unset on a headless host).
    """
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # mujoco raises FatalError without a GL context
        raise FollowerError(
            f"cannot render offscreen ({exc}); set MUJOCO_GL=egl (or osmesa) "
            "before mujoco is first imported"
        ) from exc
    # Shadows (a 4096² shadow map per light) and reflections cost ~60x the rest of the
    # frame under software GL (Mesa llvmpipe behind EGL on a CPU-only machine): 0.6 s ->
    # 10 ms per 32x24 frame here. Policies do not need them.
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    return renderer


def check_camera(model: mujoco.MjModel, camera: str, width: int, height: int) -> None:
    """Raise ValueError naming the cameras or the size limits when the request is wrong."""
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"unknown camera {camera!r}; cameras: {', '.join(names)}")
    max_w, max_h = MAX_RENDER_SIZE
    if not (0 < width <= max_w and 0 < height <= max_h):
        raise ValueError(f"image size must be within 1..{max_w} x 1..{max_h}")


@dataclass(frozen=True)
class SceneSnapshot:
    """What a camera of the scene shows at one instant."""

    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    geom_rgba: np.ndarray
    """Tasks change colours at run time (ink wiped off a board); copied per tick."""


class _ThreadScene:
    """One rendering thread's copies of the model and data, and its renderers."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = copy.deepcopy(model)
        self.data = mujoco.MjData(self.model)
        self.renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def close(self) -> None:
        for renderer in self.renderers.values():
            renderer.close()
        self.renderers.clear()


class SceneFrames:
    """Snapshots of ``data`` in the physics' thread, images of them in any other."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model = model
        self.data = data
        self._local = threading.local()
        self._scenes: list[_ThreadScene] = []
        self._scenes_lock = threading.Lock()

    def snapshot(self) -> SceneSnapshot:
        """Copy the poses and colours the cameras will show (the physics' thread)."""
        d = self.data
        return SceneSnapshot(
            qpos=d.qpos.copy(),
            mocap_pos=d.mocap_pos.copy(),
            mocap_quat=d.mocap_quat.copy(),
            geom_rgba=self.model.geom_rgba.copy(),
        )

    def render(self, snapshot: SceneSnapshot, camera: str, width: int, height: int) -> np.ndarray:
        """``(height, width, 3)`` uint8 image of ``camera`` in ``snapshot`` (any thread but
        the physics' own: it uses this thread's copies, never the live data)."""
        check_camera(self.model, camera, width, height)
        scene = self._thread_scene()
        m, d = scene.model, scene.data
        d.qpos[:] = snapshot.qpos
        d.mocap_pos[:] = snapshot.mocap_pos
        d.mocap_quat[:] = snapshot.mocap_quat
        m.geom_rgba[:] = snapshot.geom_rgba
        # Poses of bodies, geoms, cameras and lights: all a renderer reads from data.
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)
        renderer = scene.renderers.get((width, height))
        if renderer is None:
            renderer = scene.renderers[(width, height)] = make_renderer(m, width, height)
        renderer.update_scene(d, camera=camera)
        return renderer.render().copy()

    def release_thread(self) -> None:
        """Free this thread's renderers and copies (call it on the thread that rendered)."""
        scene: _ThreadScene | None = getattr(self._local, "scene", None)
        if scene is None:
            return
        scene.close()
        self._local.scene = None
        with self._scenes_lock:
            self._scenes.remove(scene)

    def close(self) -> None:
        """Free every thread's renderers (at disconnect; the threads have ended)."""
        with self._scenes_lock:
            scenes, self._scenes = self._scenes, []
        for scene in scenes:
            scene.close()

    def _thread_scene(self) -> _ThreadScene:
        scene: _ThreadScene | None = getattr(self._local, "scene", None)
        if scene is None:
            scene = self._local.scene = _ThreadScene(self.model)
            with self._scenes_lock:
                self._scenes.append(scene)
        return scene
