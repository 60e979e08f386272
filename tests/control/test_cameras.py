"""Real-rig cameras through OpenCV's VideoCapture, on a video file it wrote itself.

A video file goes through the same VideoCapture API as a V4L2 camera; it is played at
its own frame rate, so it behaves like a camera that delivers frames and then stops.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import cv2  # the dev extra installs opencv-python-headless
import numpy as np
import pytest

from gelloforce.control.cameras import (
    CameraConfig,
    CameraError,
    CameraSet,
    CameraStream,
    parse_camera_sources,
)
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from tests.waiting import wait_for

FPS = 20.0


def _video(path: Path, frames: int, bgr: tuple[int, int, int] = (0, 0, 255)) -> Path:
    """``frames`` frames of 64x48 in one colour (BGR, as OpenCV writes), at FPS."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (64, 48))
    assert writer.isOpened()
    for i in range(frames):
        frame = np.zeros((48, 64, 3), np.uint8)
        frame[:] = bgr
        frame[0, 0] = (i % 256, 0, 0)
        writer.write(frame)
    writer.release()
    return path


def test_frames_come_back_rgb_at_the_requested_size(tmp_path: Path) -> None:
    cameras = CameraSet({"wrist": str(_video(tmp_path / "red.avi", frames=200))})
    try:
        image = cameras.render("wrist", 32, 24)
        assert image.shape == (24, 32, 3) and image.dtype == np.uint8
        centre = image[12, 16].astype(int)
        assert centre[0] > 200 and centre[1] < 40 and centre[2] < 40  # red, so RGB order
        full = cameras.streams["wrist"].frame(64, 48)
        assert full.shape == (48, 64, 3)
        with pytest.raises(CameraError, match="no camera named 'scene'.*--camera-source scene="):
            cameras.render("scene", 32, 24)
    finally:
        cameras.close()


def test_a_camera_that_stops_is_reported_with_its_name_and_source(tmp_path: Path) -> None:
    source = str(_video(tmp_path / "short.avi", frames=10))  # 0.5 s at 20 fps
    stream = CameraStream("scene", source, CameraConfig(stale_after_s=0.3))
    try:
        stream.wait_first_frame()
        deadline = time.monotonic() + 10
        with pytest.raises(CameraError, match=r"camera 'scene' \(.*short.avi\) stopped"):
            while time.monotonic() < deadline:
                stream.latest_rgb()
                time.sleep(0.02)
        assert stream.frames_grabbed == 10
    finally:
        stream.close()


def test_a_missing_device_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(CameraError, match="could not open '/dev/video97'"):
        CameraSet({"wrist": "/dev/video97"})
    with pytest.raises(ValueError, match="NAME=DEVICE"):
        parse_camera_sources("wrist:/dev/video0")
    with pytest.raises(ValueError, match="twice"):
        parse_camera_sources("a=0,a=1")
    assert parse_camera_sources("wrist=/dev/video0, scene=2") == {
        "wrist": "/dev/video0",
        "scene": "2",
    }


def test_recording_from_a_camera_that_dies_ends_the_episode_not_the_loop(
    tmp_path: Path,
) -> None:
    """The recorder runs inside the loop's tick: a dead camera must not raise out of it."""
    from gelloforce.episode import list_episodes, load_episode
    from gelloforce.episode.salvage import salvage_partial
    from gelloforce.sim.demonstrations import make_loop
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task=None))
    # 8 s, then it stops: room for the 0.4 s good episode even when a loaded machine
    # starts the first tick seconds after the file was opened (3 s were not enough with
    # one core kept busy and another test beside this one).
    video = _video(tmp_path / "cam.avi", frames=int(8 * FPS))
    loop = make_loop(rig, clock="realtime")
    # The file plays in real time from the moment it is opened: open it last, so a slow
    # (loaded) machine building the rig does not use up the frames before the first tick.
    # The end of the file is seen at once (the stream says it ended), so the staleness
    # limit only has to outlast a loaded machine keeping the grabber thread off a core:
    # 0.3 s did not, with two trainings on both cores (a 0.4 s gap before the first tick).
    cameras = CameraSet({"wrist": str(video)}, CameraConfig(stale_after_s=2.0))
    try:
        recorder = EpisodeRecorder(
            50.0, RecordingConfig(cameras={"wrist": (24, 32)}), cameras.render
        )
        loop.listeners.append(recorder.on_sample)
        out = tmp_path / "episodes"
        # A good episode first: 0.4 s of real frames.
        recorder.start(out, {"task": "camera test"})
        loop.run(lambda: False, max_ticks=20)
        saved = recorder.stop(True)
        assert saved["steps"] == 20
        episode = load_episode(saved["path"])
        assert episode.images["wrist"].shape == (20, 24, 32, 3)
        assert episode.images["wrist"][:, 12, 16, 0].min() > 200  # red frames were kept
        # Then the file ends mid-episode: the loop keeps ticking, the episode is aborted.
        recorder.start(out, {"task": "camera test"})
        started = loop.tick_count
        # Until the recorder gives up on the camera (the file's end, within its 8 s on any
        # machine), and some ticks beyond: the loop goes on.
        loop.run(lambda: not recorder.recording, max_ticks=started + 50 * 30)
        loop.run(lambda: False, max_ticks=loop.tick_count + 20)
        assert loop.tick_count > started + 20 and loop.last_sample is not None
        assert not recorder.recording
        assert "camera 'wrist'" in (recorder.aborted or "")
        # The steps recorded before the camera died are kept, not deleted: the writer
        # writes the rows queued, leaves them in the .partial and says where.
        partial = out / "episode_1.hdf5.partial"
        wait_for(lambda: "steps are kept in" in (recorder.aborted or ""), 30, "the rows kept")
        why = recorder.aborted or ""
        taken = int(re.match(r"recording aborted after (\d+) steps: ", why).group(1))
        assert taken > 0 and f"{taken} steps are kept in {partial}" in why
        assert f"gelloforce dataset salvage {partial}" in why
        with pytest.raises(RuntimeError, match="recording aborted after .* stopped delivering"):
            recorder.stop(True)
        assert [p.name for p in list_episodes(out)] == [Path(saved["path"]).name]
        result = salvage_partial(partial)
        assert result.episode == out / "episode_1.hdf5" and result.steps == taken, result
        kept = load_episode(result.episode)
        assert kept.num_steps == taken and kept.images["wrist"].shape == (taken, 24, 32, 3)
        assert kept.metadata["interrupted"] and not kept.metadata["success"]
        assert "stopped delivering" in kept.metadata["interrupted_reason"]
    finally:
        cameras.close()
        rig.close()


def test_commands_refuse_camera_settings_that_cannot_work(tmp_path: Path, capsys) -> None:
    from gelloforce.app.cli import main

    real = ["--leader-port", "/dev/null", "--calibration", str(tmp_path / "c.json")]
    real += ["--robot", "127.0.0.1", "--cameras", "wrist:24x32,scene:24x32"]
    assert main(["control", *real, "--camera-source", "wrist=0"]) == 2
    assert "cameras ['scene'] have no device" in capsys.readouterr().err
    assert main(["control", *real, "--camera-source", "wrist=0,scene=1,top=2"]) == 2
    assert "names ['top']" in capsys.readouterr().err
    assert main(["control", "--sim", "--camera-source", "wrist=0"]) == 2
    assert "--camera-source is for the real rig" in capsys.readouterr().err
