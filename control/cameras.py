"""Real cameras for the hardware rig: the latest frame, never a wait inside the loop.

A USB camera delivers frames at its own pace (typically 30 Hz) and a blocking ``read()``
waits for the next one, up to a whole frame period: inside a 50 Hz tick that is a missed
deadline. Each camera therefore has a grabber thread that keeps only the newest frame.
The recorder's tick takes :meth:`CameraSet.frame_snapshot` (references to the newest
frames, control/frames.py) and its writer thread resizes them; either fails loudly,
naming the camera and its source, when the camera stops delivering, rather than
recording stale images as if nothing happened.

Capture goes through OpenCV's ``VideoCapture`` (the ``cameras`` extra installs
``opencv-python-headless``), which opens V4L2 devices (``/dev/video0`` or the index
``0``), network streams and video files. A video file is played back at its own frame
rate: a recorded camera feed can stand in for a camera in a dry run.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType

import numpy as np

#: The image size (H, W) recorded unless told: what Table I's policies were trained on
#: (the cpu preset shrinks it to 24x32 inside the model), small enough to render and
#: record two cameras at 50 Hz on a CPU-only machine.
DEFAULT_CAMERA_HW: tuple[int, int] = (48, 64)
#: The cameras recorded unless told: the wrist and scene views (the simulated scene's
#: ``sim.panda_scene.CAMERAS``; a real rig names their devices with --camera-source).
DEFAULT_CAMERA_NAMES: tuple[str, ...] = ("wrist", "scene")


def camera_spec(cameras: Mapping[str, tuple[int, int]]) -> str:
    """``{"wrist": (48, 64)}`` -> ``"wrist:48x64"``: the ``--cameras`` form."""
    return ",".join(f"{name}:{h}x{w}" for name, (h, w) in cameras.items())


#: ``--cameras`` of the default cameras at the default size.
DEFAULT_CAMERA_SPEC = camera_spec({name: DEFAULT_CAMERA_HW for name in DEFAULT_CAMERA_NAMES})


class CameraError(RuntimeError):
    """A camera could not be opened, or stopped delivering frames."""


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError:
        raise CameraError(
            "camera capture needs OpenCV: pip install 'gelloforce[cameras]' "
            "(opencv-python-headless)"
        ) from None
    return cv2


def parse_camera_sources(text: str | None) -> dict[str, str]:
    """``"wrist=/dev/video0,scene=2"`` -> {"wrist": "/dev/video0", "scene": "2"}."""
    if not text:
        return {}
    sources: dict[str, str] = {}
    for item in text.split(","):
        name, sep, source = item.partition("=")
        name, source = name.strip(), source.strip()
        if not sep or not name or not source:
            raise ValueError(f"camera source {item!r} must look like NAME=DEVICE")
        if name in sources:
            raise ValueError(f"camera {name!r} given twice")
        sources[name] = source
    return sources


@dataclass(frozen=True)
class CameraConfig:
    """How long a camera may be silent before its images count as stale."""

    #: Waiting for the first frame after opening (USB cameras take ~1 s to start).
    first_frame_timeout_s: float = 5.0
    #: No new frame for this long: the camera is considered gone (a 30 Hz camera
    #: delivers one every 33 ms; 0.5 s is 15 missed frames).
    stale_after_s: float = 0.5


class CameraStream:
    """One camera: a grabber thread holding the newest RGB frame.

    Args:
        name: the camera's name in the recording (``wrist``, ``scene``).
        source: a V4L2 device path, a device index (``"0"``), a stream URL or a video file.
    """

    def __init__(self, name: str, source: str, config: CameraConfig | None = None) -> None:
        cv2 = self._cv2 = _cv2()
        self.name = name
        self.source = source
        self.config = config or CameraConfig()
        target: int | str = int(source) if source.isdigit() else source
        self._is_file = isinstance(target, str) and os.path.isfile(target)
        self._capture = cv2.VideoCapture(target)
        if not self._capture.isOpened():
            self._capture.release()
            raise CameraError(f"camera {name!r}: could not open {source!r}")
        fps = float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0)
        #: A file is played at its own rate; a live camera paces itself.
        self._file_period_s = 1.0 / fps if self._is_file and fps > 0 else 0.0
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._frame_time = 0.0
        self._ended = False
        self.frames_grabbed = 0
        self._stop = threading.Event()
        self._opened_at = time.monotonic()
        self._thread = threading.Thread(target=self._grab, name=f"camera-{name}", daemon=True)
        self._thread.start()

    def _grab(self) -> None:
        cv2 = self._cv2
        next_t = time.monotonic()
        while not self._stop.is_set():
            ok, frame = self._capture.read()
            if not ok or frame is None:
                with self._lock:
                    self._ended = True
                return
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            with self._lock:
                self._frame = rgb
                self._frame_time = time.monotonic()
                self.frames_grabbed += 1
            if self._file_period_s:
                next_t += self._file_period_s
                self._stop.wait(max(0.0, next_t - time.monotonic()))

    def wait_first_frame(self) -> None:
        """Block until the first frame arrives (call once, before the loop starts)."""
        deadline = self._opened_at + self.config.first_frame_timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._frame is not None or self._ended:
                    break
            time.sleep(0.01)
        self.latest_rgb()  # raises with the reason if there is still no frame

    def latest_rgb(self) -> np.ndarray:
        """The newest frame, (H, W, 3) uint8 RGB, at the camera's own size."""
        with self._lock:
            frame, stamp, ended = self._frame, self._frame_time, self._ended
        now = time.monotonic()
        if frame is None:
            state = "delivered no frame" + (" and closed" if ended else " yet")
            raise CameraError(f"camera {self.name!r} ({self.source}) {state}")
        silent_s = now - stamp
        if ended or silent_s > self.config.stale_after_s:
            raise CameraError(
                f"camera {self.name!r} ({self.source}) stopped delivering frames "
                f"{silent_s:.1f} s ago" + (" (stream ended)" if ended else "")
            )
        return frame

    def frame(self, width: int, height: int) -> np.ndarray:
        """The newest frame resized to ``height`` x ``width`` (area filter, as for training)."""
        return resized(self.latest_rgb(), width, height)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._capture.release()


def resized(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """``rgb`` at ``height`` x ``width`` (area filter, as for training), always a new array."""
    if rgb.shape[:2] == (height, width):
        return rgb.copy()
    cv2 = _cv2()
    out: np.ndarray = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return out


class CameraSet:
    """Named cameras with the same ``render(name, width, height)`` as the simulated rig."""

    def __init__(self, sources: Mapping[str, str], config: CameraConfig | None = None) -> None:
        self.streams: dict[str, CameraStream] = {}
        try:
            for name, source in sources.items():
                self.streams[name] = CameraStream(name, source, config)
            for stream in self.streams.values():
                stream.wait_first_frame()
        except BaseException:
            self.close()
            raise

    def render(self, camera: str, width: int, height: int) -> np.ndarray:
        stream = self.streams.get(camera)
        if stream is None:
            raise CameraError(
                f"no camera named {camera!r} on this rig (configured: "
                f"{', '.join(sorted(self.streams)) or 'none'}); give it with "
                f"--camera-source {camera}=/dev/videoN"
            )
        return stream.frame(width, height)

    def frame_snapshot(self) -> dict[str, np.ndarray]:
        """Every camera's newest frame, as held now (in the tick: references only).

        The grabber threads replace their frame with a new array and never write into
        one they handed out, so holding the reference keeps the tick's image.

        Raises:
            CameraError: a camera stopped delivering frames.
        """
        return {name: stream.latest_rgb() for name, stream in self.streams.items()}

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        """Off the tick: ``camera``'s frame in a :meth:`frame_snapshot`, resized."""
        if not isinstance(snapshot, dict) or camera not in snapshot:
            raise CameraError(f"no frame of camera {camera!r} in this snapshot")
        return resized(snapshot[camera], width, height)

    def release_render_thread(self) -> None:
        """Resizing keeps nothing per thread."""

    def close(self) -> None:
        for stream in self.streams.values():
            stream.close()
        self.streams.clear()
