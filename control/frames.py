"""Camera images in two halves: a snapshot taken in the tick, the pixels made elsewhere.

The recorder must store, with each recorded tick, the images of that tick. Making the
pixels is slow (a MuJoCo scene rendered under software GL, a camera frame resized), and
the tick must only compute (docs/control.md, "the tick only computes"). So a frame
source splits the work:

- :meth:`FrameSource.frame_snapshot` runs in the tick and copies what the images will
  show, cheaply: in simulation the scene's poses (``qpos``, mocap poses, colours), on
  the robot a reference to each camera's newest frame.
- :meth:`FrameSource.render_snapshot` runs on the recorder's writer thread and turns a
  snapshot into pixels. It never touches what the tick is changing, so the images are
  those of the tick even when the writer runs seconds behind.
- :meth:`FrameSource.release_render_thread` is called on the writer thread when it ends,
  to free what rendering kept there (GL contexts are bound to the thread that made them).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class FrameSource(Protocol):
    """What the recorder needs from a rig to store camera images."""

    def frame_snapshot(self) -> object:
        """In the tick: what the images of this tick will show (cheap, no rendering).

        Raises:
            Exception: a camera that stopped delivering frames (the episode is aborted).
        """
        ...

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        """Off the tick: ``(height, width, 3)`` uint8 pixels of ``camera`` in ``snapshot``."""
        ...

    def release_render_thread(self) -> None:
        """On the rendering thread as it ends: free what rendering kept for it."""
        ...


class LiveFrames:
    """A plain ``render(camera, width, height)`` callable as a frame source.

    A callable has no state to snapshot, and nothing says it is safe to call while the
    tick changes the scene, so it is called in the tick, as recorders did before the
    writer thread: correct, but the tick pays for the pixels. Rigs are frame sources
    themselves and are given to the recorder as they are; this is for a synthetic
    pattern or a test's images.
    """

    def __init__(
        self, render: Callable[[str, int, int], np.ndarray], cameras: Mapping[str, tuple[int, int]]
    ) -> None:
        self._render = render
        self._cameras = dict(cameras)

    def frame_snapshot(self) -> object:
        return {
            name: self._render(name, width, height)
            for name, (height, width) in self._cameras.items()
        }

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        if not isinstance(snapshot, dict) or camera not in snapshot:
            raise ValueError(f"no image of camera {camera!r} in this snapshot")
        image: np.ndarray = snapshot[camera]
        return image

    def release_render_thread(self) -> None:
        """Nothing is kept per thread."""
