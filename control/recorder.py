"""Records teleoperation ticks into 50 Hz episodes with force and camera images.

The recorder is a loop listener: it sees every tick's :class:`LoopSample` and keeps one
in ``rate_hz / record_hz``, so the control loop can run faster (500 Hz+) than the data
the policy will be trained on. Files are written by :class:`episode.EpisodeWriter`
(crash-safe; ``discard`` leaves nothing behind).

Layout: ``qpos`` = leader joints + gripper (the operator's commanded configuration),
``action`` = the leader joint target sent to the follower this tick, ``follower/qpos`` =
the follower's joints + gripper, ``effort`` = the follower's estimated ``tau_ext``. ACT
policies read the follower's joints as their state (``learning.act.config.state_source``),
as in ACT, where the puppet arm's joints are the observation and the master's the action.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gelloforce.control.loop import LoopSample

Renderer = Callable[[str, int, int], np.ndarray]


@dataclass
class RecordingConfig:
    """What an episode contains."""

    record_hz: float = 50.0
    #: Camera name -> (height, width); empty for a force/position-only dataset.
    cameras: Mapping[str, tuple[int, int]] | None = None

    def __post_init__(self) -> None:
        if self.record_hz <= 0:
            raise ValueError("record_hz must be > 0")
        self.cameras = dict(self.cameras or {})


class EpisodeRecorder:
    """Start/stop/discard episodes; feed it every loop tick via :meth:`on_sample`."""

    def __init__(
        self,
        loop_rate_hz: float,
        config: RecordingConfig,
        renderer: Renderer | None = None,
        *,
        env_state: Callable[[], np.ndarray] | None = None,
        label_offset: Callable[[], np.ndarray | None] | None = None,
    ) -> None:
        """``env_state`` (simulation) returns the task objects' state to store with each
        step; ``label_offset`` returns a (7,) joint offset the operator added on purpose
        this tick (DART noise, :mod:`gelloforce.sim.dart`) that the stored ``action`` must not
        contain: the label is what the operator meant, the leader shows what it did."""
        ratio = loop_rate_hz / config.record_hz
        if abs(ratio - round(ratio)) > 1e-6 or ratio < 1:
            raise ValueError(
                f"loop rate {loop_rate_hz} Hz must be an integer multiple of the record rate {config.record_hz} Hz"
            )
        if config.cameras and renderer is None:
            raise ValueError("cameras requested but no renderer given")
        self.decimation = round(ratio)
        self.config = config
        self.renderer = renderer
        self.env_state = env_state
        self.label_offset = label_offset
        self._writer: Any = None
        self._cameras: dict[str, tuple[int, int]] = {}
        """The cameras of the episode being recorded (all configured, or none)."""
        self._t0: float | None = None
        self._ticks = 0
        self._lock = threading.Lock()
        #: Why the last episode was aborted mid-recording (a camera that stopped), or None.
        self.aborted: str | None = None

    @property
    def recording(self) -> bool:
        return self._writer is not None

    @property
    def steps(self) -> int:
        return 0 if self._writer is None else self._writer.num_steps

    def start(
        self,
        out_dir: str | Path,
        metadata: Mapping[str, Any],
        episode: int | str | None = None,
        *,
        images: bool = True,
    ) -> Path:
        """Open the next episode; ``images=False`` records it without the cameras (no
        rendering in the tick, e.g. a study trial, where only the loop's rate matters)."""
        from gelloforce.episode import EpisodeWriter, next_episode_index

        with self._lock:
            if self._writer is not None:
                raise RuntimeError("an episode is already being recorded; stop or discard it first")
            out_dir = Path(out_dir)
            index = next_episode_index(out_dir) if episode is None else episode
            meta = {**metadata, "record_hz": self.config.record_hz}
            self._cameras = dict(self.config.cameras or {}) if images else {}
            self._writer = EpisodeWriter(
                out_dir, index, cameras=self._cameras, dof=8, metadata=meta
            )
            self._t0 = None
            self._ticks = 0
            self.aborted = None
            return self._writer.final_path

    def on_sample(self, sample: LoopSample) -> None:
        with self._lock:
            if self._writer is None:
                return
            take = self._ticks % self.decimation == 0
            self._ticks += 1
            if not take:
                return
            if self._t0 is None:
                self._t0 = sample.t_s
            try:
                images = {
                    name: self.renderer(name, hw[1], hw[0])  # type: ignore[misc]
                    for name, hw in self._cameras.items()
                }
            except Exception as exc:
                # This runs inside the control loop's tick: raising would stop the loop
                # (and the follower with it) over a camera. End the episode instead; an
                # episode with a hole in its images is not a demonstration.
                self.aborted = f"recording aborted after {self._writer.num_steps} steps: {exc}"
                writer, self._writer = self._writer, None
                writer.discard()
                return
            q_leader = np.append(sample.q_leader, sample.gripper_leader)
            q_target = np.asarray(sample.q_target, dtype=float)
            offset = None if self.label_offset is None else self.label_offset()
            if offset is not None:
                q_target = q_target - np.asarray(offset, dtype=float)
            self._writer.append(
                qpos=q_leader,
                qvel=np.append(sample.dq_leader, 0.0),
                tau_ext_nm=sample.tau_ext,
                action=np.append(q_target, sample.gripper_leader),
                follower_qpos=np.append(sample.q_follower, sample.gripper_follower),
                follower_qvel=np.append(sample.dq_follower, 0.0),
                leader_present_current_ma=sample.leader_present_current_ma,
                leader_goal_current_ma=sample.leader_goal_current_ma,
                leader_torque_nm=np.append(sample.tau_leader, 0.0),
                timestamp_s=sample.t_s - self._t0,
                images=images,
                tau_ext_true_nm=sample.tau_ext_true,
                env_state=None if self.env_state is None else self.env_state(),
            )

    def stop(self, success: bool | None, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        with self._lock:
            if self._writer is None:
                raise RuntimeError(self.aborted or "no episode is being recorded")
            writer, self._writer = self._writer, None
            steps = writer.num_steps
            if steps == 0:
                writer.discard()
                raise RuntimeError("the episode has no steps; discarded")
            path = writer.finish(
                bool(success), dict(extra or {}, success_labelled=success is not None)
            )
            return {"path": str(path), "steps": steps}

    def discard(self) -> dict[str, Any]:
        with self._lock:
            if self._writer is None:
                raise RuntimeError(self.aborted or "no episode is being recorded")
            writer, self._writer = self._writer, None
            writer.discard()
            return {"discarded": True}
