"""The control process: owns the rig, runs the loop on its clock, serves IPC.

``gelloforce control`` runs this. The loop thread is the main thread; a command thread
answers the REP socket by queueing work onto the loop (``TeleopLoop.submit``), so
commands take effect between ticks and never race the tick. Telemetry is published by a
loop listener with a non-blocking send. SIGTERM and SIGINT stop the loop at a tick
boundary; the leader is then set limp and an unfinished episode is discarded, so a
stopped process leaves neither current on the servos nor a half-written file.
"""

from __future__ import annotations

import signal
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gelloforce.control.clock import CLOCKS
from gelloforce.control.ipc import CommandServer, ControlEndpoints, TelemetryPublisher
from gelloforce.control.loop import LoopConfig, LoopSample, TeleopLoop
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig


@dataclass
class ControlProcessConfig:
    """Settings of one control process."""

    endpoints: ControlEndpoints = field(default_factory=ControlEndpoints)
    loop: LoopConfig = field(default_factory=LoopConfig)
    clock: str = "realtime"
    #: Publish one telemetry sample every N ticks (1 = at the control rate).
    telemetry_every: int = 1
    data_dir: Path = Path("data")
    recording: RecordingConfig = field(default_factory=RecordingConfig)

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {sorted(CLOCKS)}")
        if self.telemetry_every < 1:
            raise ValueError("telemetry_every must be >= 1")


def telemetry_message(
    sample: LoopSample, loop: TeleopLoop, extra: dict[str, Any]
) -> dict[str, Any]:
    return {
        "t_s": sample.t_s,
        "tick": sample.tick,
        "q_leader": sample.q_leader,
        "gripper_leader": sample.gripper_leader,
        "q_follower": sample.q_follower,
        "gripper_follower": sample.gripper_follower,
        "q_target": sample.q_target,
        "tau_ext": sample.tau_ext,
        "tau_ext_true": sample.tau_ext_true,
        "leader_goal_current_ma": sample.leader_goal_current_ma,
        "leader_present_current_ma": sample.leader_present_current_ma,
        "tau_leader": sample.tau_leader,
        "engaged": sample.engaged,
        "estop": sample.estop,
        "fault": sample.fault,
        "controller": sample.controller,
        "k_f": sample.k_f,
        "overruns": loop.clock.overruns,
        "bus_errors": loop.bus_errors,
        "stage_us": {k: v * 1e6 for k, v in sample.stage_s.items()},
        **extra,
    }


class ControlProcess:
    """Rig + loop + recorder + IPC, with a clean shutdown."""

    def __init__(
        self, rig: Any, config: ControlProcessConfig, task_name: str | None, sim: bool
    ) -> None:
        self.rig = rig
        self.config = config
        self.task_name = task_name
        self.sim = sim
        clock = CLOCKS[config.clock](config.loop.rate_hz)
        self.loop = TeleopLoop.for_rig(rig, config.loop, clock=clock)
        renderer = rig.render if config.recording.cameras else None
        self.recorder = EpisodeRecorder(config.loop.rate_hz, config.recording, renderer)
        self.loop.listeners.append(self.recorder.on_sample)
        self.publisher = TelemetryPublisher(config.endpoints.telemetry)
        self.loop.listeners.append(self._publish)
        self.server = CommandServer(
            config.endpoints.command, self._handle, keys_dir=config.endpoints.keys_dir
        )
        self._stop = threading.Event()
        self._tick_times: deque[float] = deque(maxlen=max(2, int(config.loop.rate_hz) + 1))
        self.measured_rate_hz = 0.0

    # -- telemetry -------------------------------------------------------------------------
    def _publish(self, sample: LoopSample) -> None:
        import time

        # Achieved rate over the last second of ticks (ticks / elapsed), which is what the
        # operator's health view means by "loop rate"; averaging 1/dt would overstate it.
        self._tick_times.append(time.monotonic())
        if len(self._tick_times) >= 2:
            span = self._tick_times[-1] - self._tick_times[0]
            if span > 0:
                self.measured_rate_hz = (len(self._tick_times) - 1) / span
        if sample.tick % self.config.telemetry_every:
            return
        extra: dict[str, Any] = {
            "measured_rate_hz": self.measured_rate_hz,
            "recording": self.recorder.recording,
            "episode_steps": self.recorder.steps,
            "task": self.task_name,
        }
        if self.sim:
            extra["hand_target"] = self.rig.gello.hand.target_q_rad
            # Full MuJoCo qpos: the viewer replays it on its own copy of the model, which
            # shows the task objects without a per-task telemetry schema.
            extra["object_qpos"] = self.rig.follower.data.qpos.tolist()
        self.publisher.publish(telemetry_message(sample, self.loop, extra))

    # -- commands ----------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        return {
            **self.loop.status(),
            "measured_rate_hz": self.measured_rate_hz,
            "recording": self.recorder.recording,
            "episode_steps": self.recorder.steps,
            "recording_aborted": self.recorder.aborted,
            "task": self.task_name,
            "sim": self.sim,
            "bus": self.rig.bus.stats.as_dict(),
        }

    def _handle(self, command: str, args: dict[str, Any]) -> dict[str, Any]:
        if command == "status":
            return self.loop.submit(self.status)
        if command == "shutdown":
            self._stop.set()
            return {"stopping": True}
        handler = getattr(self, f"_cmd_{command}")
        return self.loop.submit(lambda: handler(**args))

    def _cmd_engage(self) -> dict[str, Any]:
        self.loop.engage()
        return {"engaged": True}

    def _cmd_disengage(self) -> dict[str, Any]:
        self.loop.disengage()
        return {"engaged": False}

    def _cmd_estop(self) -> dict[str, Any]:
        self.loop.estop()
        return {"estop": True}

    def _cmd_clear_estop(self) -> dict[str, Any]:
        self.loop.clear_estop()
        return {"estop": False}

    def _cmd_set_controller(self, name: str) -> dict[str, Any]:
        self.loop.set_controller(str(name))
        return {"controller": self.loop.controller}

    def _cmd_set_kf(self, k_f: float) -> dict[str, Any]:
        self.loop.set_kf(float(k_f))
        return {"k_f": self.loop.k_f}

    def _cmd_set_hand_target(self, q_rad: list[float], gripper: float) -> dict[str, Any]:
        if not self.sim:
            raise RuntimeError("set_hand_target only exists for the simulated operator hand")
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError("q_rad must be 7 finite joint angles")
        grip = float(gripper)
        if not np.isfinite(grip):  # np.clip keeps NaN: the hand would chase it
            raise ValueError(f"gripper must be a finite fraction in [0, 1], got {gripper!r}")
        self.rig.set_hand_target(q, float(np.clip(grip, 0.0, 1.0)))
        return {"hand_target": q}

    def _cmd_reset_task(self, seed: int | None) -> dict[str, Any]:
        if not self.sim:
            raise RuntimeError("reset_task needs the simulated rig; reset real tasks by hand")
        if self.loop.engaged:
            raise RuntimeError("disengage before resetting the task")
        return {"seed": self.rig.reset(seed)}

    def _cmd_start_episode(self, out_dir: str, metadata: dict[str, Any]) -> dict[str, Any]:
        metadata = dict(metadata or {})
        # ``record_images: false`` records this episode without the cameras.
        images = bool(metadata.pop("record_images", True))
        meta = {
            "task": self.task_name,
            "rate_hz": self.config.loop.rate_hz,
            "seed": getattr(self.rig, "seed", None),
            "calibration": self.rig.calibration.to_toml(),
            **metadata,
            # What the loop runs, never what a caller says it should run.
            "sim": self.sim,
            "controller": self.loop.controller,
            "k_f": self.loop.k_f,
        }
        path = self.recorder.start(self._confined(out_dir), meta, images=images)
        return {"path": str(path)}

    def _confined(self, out_dir: str) -> Path:
        """``out_dir`` resolved (symlinks too); refused unless it lies in the data directory.

        Whoever reaches the command socket chooses where episodes go; confining them
        keeps that from writing anywhere the control process's user may write.
        """
        # Relative paths mean what they meant before: relative to the working directory,
        # which the web process shares with the child it starts (both say "data/...").
        root = Path(self.config.data_dir).resolve()
        path = Path(str(out_dir)).resolve()
        if path != root and root not in path.parents:
            raise ValueError(f"out_dir must lie inside the data directory {root}, got {out_dir!r}")
        return path

    def _cmd_stop_episode(self, success: bool | None) -> dict[str, Any]:
        if success is None and self.sim and self.rig.task is not None:
            success = bool(self.rig.task.success(self.rig.follower.model, self.rig.follower.data))
        return self.recorder.stop(success)

    def _cmd_discard_episode(self) -> dict[str, Any]:
        return self.recorder.discard()

    # -- life cycle ----------------------------------------------------------------------------
    def request_stop(self, *_: object) -> None:
        self._stop.set()

    def run(self, max_ticks: int | None = None, ready: Any = None) -> None:
        self.server.start()
        if ready is not None:
            ready()
        try:
            self.loop.run(self._stop.is_set, max_ticks=max_ticks)
        finally:
            self.close()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)

    def close(self) -> None:
        self.server.stop()
        if self.recorder.recording:
            self.recorder.discard()
        try:
            self.rig.close()
        finally:
            self.publisher.close()
