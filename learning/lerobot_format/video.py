"""Camera streams as MP4 through PyAV: the episodes of one camera in one file.

Frame ``n`` of the file (counted over all episodes) has the presentation time ``n / fps``,
so an episode starting at global frame ``s`` occupies ``[s / fps, (s + T) / fps)``: the
``from_timestamp`` / ``to_timestamp`` LeRobot keeps per episode and adds to the frame's own
``timestamp`` when it decodes.

The default is H.264 in yuv420p, which FFmpeg-based decoders (torchcodec, PyAV) and
browsers read; ``yuv444p`` keeps full colour resolution (with ``crf=0`` it is lossless for
8-bit RGB in practice), at the price of files some players refuse.
"""

from __future__ import annotations

import fractions
import os
from collections.abc import Iterator
from pathlib import Path

import av
import numpy as np

from gelloforce.learning.lerobot_format.schema import DEFAULT_CRF, DEFAULT_PIX_FMT, PIX_FMTS

DEFAULT_CODEC = "libx264"
#: Keyframe every other frame, as LeRobot's encoder: random access stays cheap.
DEFAULT_GOP = 2


class VideoWriter:
    """Append (H, W, 3) uint8 frames to one MP4 file."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        fps: int,
        height: int,
        width: int,
        *,
        codec: str = DEFAULT_CODEC,
        pix_fmt: str = DEFAULT_PIX_FMT,
        crf: int = DEFAULT_CRF,
        gop: int = DEFAULT_GOP,
    ) -> None:
        if pix_fmt not in PIX_FMTS:
            raise ValueError(f"pix_fmt must be one of {PIX_FMTS}, got {pix_fmt!r}")
        if pix_fmt == "yuv420p" and (height % 2 or width % 2):
            pix_fmt = "yuv444p"  # 4:2:0 needs even sizes
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.height, self.width = height, width
        container = av.open(str(self.path), "w")
        stream = container.add_stream(codec, rate=fps)
        if not isinstance(stream, av.VideoStream):
            container.close()
            raise ValueError(f"{codec!r} is not a video codec")
        self._container: av.container.OutputContainer | None = container
        self._stream = stream
        self._stream.width = width
        self._stream.height = height
        self._stream.pix_fmt = pix_fmt
        self._stream.time_base = fractions.Fraction(1, fps)
        self._stream.options = {"crf": str(crf), "g": str(gop), "threads": "1"}
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            raise ValueError(
                f"{self.path.name}: frame {self.frames} is {image.dtype} {image.shape}, "
                f"expected uint8 {(self.height, self.width, 3)}"
            )
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        frame.pts = self.frames
        if self._container is None:
            raise ValueError(f"{self.path.name}: the video is closed")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._container is None:
            return
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._container = None

    def info(self) -> dict[str, int | str | bool | None]:
        """The ``info`` block LeRobot keeps for a video feature in info.json."""
        with av.open(str(self.path)) as container:
            stream = container.streams.video[0]
            return {
                "video.height": stream.height,
                "video.width": stream.width,
                "video.codec": stream.codec_context.codec.canonical_name,
                "video.pix_fmt": stream.pix_fmt,
                "video.is_depth_map": False,
                "video.fps": int(stream.base_rate or stream.average_rate or 0),
                "video.channels": 3,
                "has_audio": False,
            }


def read_frames(
    path: str | os.PathLike[str], from_s: float, to_s: float, fps: int
) -> Iterator[tuple[int, np.ndarray]]:
    """(frame number since ``from_s``, RGB frame) for the frames in ``[from_s, to_s)``."""
    half = 0.5 / fps
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        time_base = stream.time_base
        if time_base is None:
            raise ValueError(f"{path}: the video stream has no time base")
        if from_s > 0:
            # Seek to the keyframe at or before the start, then decode forward.
            container.seek(int(from_s / time_base), stream=stream, backward=True)
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            t_s = float(frame.pts * time_base)
            if t_s < from_s - half:
                continue
            if t_s >= to_s - half:
                break
            yield int(round((t_s - from_s) * fps)), frame.to_ndarray(format="rgb24")
