"""Records teleoperation ticks into 50 Hz episodes with force and camera images.

The recorder is a loop listener: it sees every tick's :class:`LoopSample` and keeps one
in ``rate_hz / record_hz``, so the control loop can run faster (500 Hz+) than the data
the policy will be trained on. Files are written by :class:`episode.EpisodeWriter`
(crash-safe; ``discard`` leaves nothing behind).

The tick only hands over: :meth:`EpisodeRecorder.on_sample` copies the sample's vectors
and a frame snapshot (:mod:`gelloforce.control.frames`) into a bounded queue, and the
writer thread (:mod:`gelloforce.control.recording_worker`) renders the images, writes
the rows and digests and finishes the file. A writer that falls more than
``RecordingConfig.backlog_s`` behind makes the tick drop rows, counted in
``dropped_steps`` and in the control process's status, rather than wait; stepped runs
(demonstrations, benchmarks) ask it to wait instead, since nothing there is real-time.
Starting, stopping and discarding are split the same way: ``request_*`` flips the
state at the tick boundary and returns a future that another thread waits for.

Layout: ``qpos`` = leader joints + gripper (the operator's commanded configuration),
``action`` = the leader joint target sent to the follower this tick, ``follower/qpos`` =
the follower's joints + gripper, ``effort`` = the follower's estimated ``tau_ext``. ACT
policies read the follower's joints as their state (``learning.act.config.state_source``),
as in ACT, where the puppet arm's joints are the observation and the master's the action.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gelloforce.control.frames import FrameSource, LiveFrames
from gelloforce.control.loop import LoopSample
from gelloforce.control.recording_worker import (
    EpisodeGone,
    EpisodeJob,
    EpisodeSaved,
    RecordingWorker,
    Row,
)

Renderer = Callable[[str, int, int], np.ndarray]

#: What the tick does when the writer is ``backlog_s`` behind.
WHEN_BEHIND = ("drop", "wait")


@dataclass
class RecordingConfig:
    """What an episode contains, and how far the writer may fall behind."""

    record_hz: float = 50.0
    #: Camera name -> (height, width); empty for a force/position-only dataset.
    cameras: Mapping[str, tuple[int, int]] | None = None
    #: Seconds of recording the writer may be behind the tick (a slow disk, a render
    #: that stalls) before rows are dropped or waited for.
    backlog_s: float = 5.0
    #: ``drop`` (real-time loops: count the row as dropped, never block the tick) or
    #: ``wait`` (stepped runs: the tick waits for room, the episode stays complete).
    when_behind: str = "drop"

    def __post_init__(self) -> None:
        if self.record_hz <= 0:
            raise ValueError("record_hz must be > 0")
        if not self.backlog_s > 0:
            raise ValueError(f"backlog_s must be > 0, got {self.backlog_s}")
        if self.when_behind not in WHEN_BEHIND:
            raise ValueError(f"when_behind must be one of {WHEN_BEHIND}, got {self.when_behind!r}")
        self.cameras = dict(self.cameras or {})

    @property
    def max_backlog_rows(self) -> int:
        return max(1, round(self.backlog_s * self.record_hz))


class EpisodeRecorder:
    """Start/stop/discard episodes; feed it every loop tick via :meth:`on_sample`."""

    def __init__(
        self,
        loop_rate_hz: float,
        config: RecordingConfig,
        frames: FrameSource | Renderer | None = None,
        *,
        env_state: Callable[[], np.ndarray] | None = None,
        label_offset: Callable[[], np.ndarray | None] | None = None,
    ) -> None:
        """``frames`` makes the images: a rig (a :class:`FrameSource`: snapshots in the
        tick, pixels on the writer thread), or a plain ``render(camera, width, height)``
        callable, which is called in the tick (:class:`LiveFrames`). ``env_state`` (simulation) returns the task objects' state
        to store with each step; ``label_offset`` returns a (7,) joint offset the
        operator added on purpose this tick (DART noise, :mod:`gelloforce.sim.dart`) that
        the stored ``action`` must not contain: the label is what the operator meant,
        the leader shows what it did."""
        ratio = loop_rate_hz / config.record_hz
        if abs(ratio - round(ratio)) > 1e-6 or ratio < 1:
            raise ValueError(
                f"loop rate {loop_rate_hz} Hz must be an integer multiple of the record rate {config.record_hz} Hz"
            )
        if config.cameras and frames is None:
            raise ValueError("cameras requested but no renderer given")
        if frames is not None and not isinstance(frames, FrameSource):
            frames = LiveFrames(frames, config.cameras or {})
        self.decimation = round(ratio)
        self.config = config
        self.frames: FrameSource | None = frames
        self.env_state = env_state
        self.label_offset = label_offset
        self._worker = RecordingWorker(frames, config.max_backlog_rows)
        self._job: EpisodeJob | None = None
        self._t0: float | None = None
        self._ticks = 0
        self._lock = threading.Lock()
        self._aborted: str | None = None

    @property
    def recording(self) -> bool:
        """Whether the tick is taking rows (False as soon as the writer gives up)."""
        job = self._job
        return job is not None and job.failed is None

    @property
    def steps(self) -> int:
        """Rows taken in the episode being recorded (written or still queued)."""
        job = self._job
        return 0 if job is None else job.taken

    @property
    def dropped(self) -> int:
        """Rows the episode being recorded lost because the writer was too far behind."""
        job = self._job
        return 0 if job is None else job.dropped

    @property
    def backlog(self) -> int:
        """Rows waiting for the writer thread."""
        return self._worker.backlog

    @property
    def aborted(self) -> str | None:
        """Why the last episode was aborted mid-recording (a camera, the disk), or None."""
        job = self._job
        if job is not None and job.failed is not None:
            return job.failed
        return self._aborted

    # -- at the tick boundary (the loop thread): state flips, no I/O -----------------------
    def request_start(
        self,
        out_dir: str | Path,
        metadata: Mapping[str, object],
        episode: int | str | None = None,
        *,
        images: bool = True,
    ) -> Future[Path]:
        """Begin taking rows for a new episode; the future gives its path once the writer
        has opened the file (or the reason it could not). ``images=False`` records it
        without the cameras, e.g. a study trial, where only the loop's rate matters."""
        with self._lock:
            self._reap()
            if self._job is not None:
                raise RuntimeError("an episode is already being recorded; stop or discard it first")
            cameras = dict(self.config.cameras or {}) if images else {}
            job = EpisodeJob(
                out_dir=Path(out_dir),
                index=episode,
                cameras=cameras,
                metadata={**metadata, "record_hz": self.config.record_hz},
            )
            self._worker.submit_open(job)
            self._job = job
            self._t0 = None
            self._ticks = 0
            self._aborted = None
            return job.opened

    def request_stop(
        self, success: bool | None, extra: Mapping[str, object] | None = None
    ) -> Future[EpisodeSaved]:
        """Stop taking rows now; the future gives ``{"path", "steps", "dropped"}`` once
        the writer has written the rest and published the file."""
        with self._lock:
            job = self._detach()
            if job.taken == 0:
                self._worker.submit_discard(job)
                raise RuntimeError("the episode has no steps; discarded")
            labels = dict(extra or {}, success_labelled=success is not None)
            return self._worker.submit_finish(job, bool(success), labels)

    def request_discard(self) -> Future[EpisodeGone]:
        """Stop taking rows and delete the episode; the future resolves when it is gone."""
        with self._lock:
            return self._worker.submit_discard(self._detach())

    def _detach(self) -> EpisodeJob:
        job = self._job
        if job is None or job.failed is not None:
            self._reap()
            raise RuntimeError(self._aborted or "no episode is being recorded")
        self._job = None
        return job

    def _reap(self) -> None:
        """Forget an episode the writer gave up on, keeping why."""
        job = self._job
        if job is not None and job.failed is not None:
            self._aborted = job.failed
            self._job = None

    # -- blocking forms, for callers that own the loop's thread between ticks --------------
    def start(
        self,
        out_dir: str | Path,
        metadata: Mapping[str, object],
        episode: int | str | None = None,
        *,
        images: bool = True,
        timeout_s: float = 30.0,
    ) -> Path:
        """:meth:`request_start` and wait for the file to be opened."""
        return self.request_start(out_dir, metadata, episode, images=images).result(timeout_s)

    def stop(
        self,
        success: bool | None,
        extra: Mapping[str, object] | None = None,
        timeout_s: float = 60.0,
    ) -> EpisodeSaved:
        """:meth:`request_stop` and wait for the published file."""
        return self.request_stop(success, extra).result(timeout_s)

    def discard(self, timeout_s: float = 30.0) -> EpisodeGone:
        """:meth:`request_discard` and wait until the file is gone."""
        return self.request_discard().result(timeout_s)

    def close(self, timeout_s: float = 30.0) -> None:
        """Discard an episode still being recorded, let the writer finish, end it."""
        with self._lock:
            if self._job is not None:
                self._worker.submit_discard(self._job)
                self._job = None
        self._worker.close(timeout_s)

    # -- the tick ------------------------------------------------------------------------
    def on_sample(self, sample: LoopSample) -> None:
        """Hand the tick's row to the writer (no rendering, no I/O here)."""
        with self._lock:
            job = self._job
            if job is None or job.failed is not None:
                return
            take = self._ticks % self.decimation == 0
            self._ticks += 1
            if not take:
                return
            if self._t0 is None:
                self._t0 = sample.t_s
            snapshot: object = None
            if job.cameras:
                try:
                    snapshot = self.frames.frame_snapshot()  # type: ignore[union-attr]
                except Exception as exc:
                    # Raising would stop the loop (and the follower with it) over a
                    # camera. End the episode instead (a hole in its images would make
                    # it no demonstration), and keep the steps taken so far for salvage:
                    # the writer finishes the rows queued, then leaves them in the
                    # ``.partial`` and says where (``aborted``).
                    why = f"recording aborted after {job.taken} steps: {exc}"
                    job.failed = f"{why}; its steps are being kept for `gelloforce dataset salvage`"
                    self._worker.submit_keep(job, why)
                    return
            q_target = np.asarray(sample.q_target, dtype=float)
            offset = None if self.label_offset is None else self.label_offset()
            if offset is not None:
                q_target = q_target - np.asarray(offset, dtype=float)
            fields: dict[str, object] = {
                "qpos": np.append(sample.q_leader, sample.gripper_leader),
                "qvel": np.append(sample.dq_leader, 0.0),
                "tau_ext_nm": np.array(sample.tau_ext, dtype=float),
                "action": np.append(q_target, sample.gripper_leader),
                "follower_qpos": np.append(sample.q_follower, sample.gripper_follower),
                "follower_qvel": np.append(sample.dq_follower, 0.0),
                "leader_present_current_ma": _copied(sample.leader_present_current_ma),
                "leader_goal_current_ma": _copied(sample.leader_goal_current_ma),
                "leader_torque_nm": np.append(sample.tau_leader, 0.0),
                "timestamp_s": sample.t_s - self._t0,
                "tau_ext_true_nm": _copied(sample.tau_ext_true),
                "env_state": None if self.env_state is None else _copied(self.env_state()),
            }
            wait = self.config.when_behind == "wait"
            if self._worker.offer_row(job, Row(fields, snapshot), wait=wait):
                job.taken += 1
            else:
                job.dropped += 1


def _copied(value: np.ndarray | None) -> np.ndarray | None:
    """An array the tick may overwrite later, copied now (None stays None)."""
    return None if value is None else np.array(value, dtype=float)
