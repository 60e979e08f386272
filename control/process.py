"""The control process: owns the rig, runs the loop on its clock, serves IPC.

``gelloforce control`` runs this. The loop thread is the main thread; a command thread
answers the REP socket by queueing work onto the loop (``TeleopLoop.submit``), so
commands take effect between ticks and never race the tick. Telemetry is published by a
loop listener with a non-blocking send. SIGTERM and SIGINT stop the loop at a tick
boundary; the leader is then set limp and an unfinished episode is discarded, so a
stopped process leaves neither current on the servos nor a half-written file.

What crosses the sockets is typed in ``control/messages.py``: commands arrive decoded
and are dispatched by their class to the method that declares it with ``@handles``
(each answers with the command's own reply dataclass); status and telemetry go out as
:class:`~control.messages.ControlStatus` and :class:`~control.messages.Telemetry`.
A follower that can fault (the FR3) is watched by the loop itself every tick
(``control/loop.py``); ``recover`` runs the robot's error recovery on the command
thread, so the loop keeps ticking (disengaged) while libfranka takes its second.

Recording never stalls the tick either: the recorder hands each row to its writer thread
(``control/recorder.py``), and ``stop_episode`` / ``discard_episode`` flip the state at a
tick boundary and return a future that the command thread, not the loop, waits for
(up to the command's own timeout, ``messages.command_timeout_s``).
"""

from __future__ import annotations

import signal
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np

from gelloforce.control import messages as msg
from gelloforce.control.clock import CLOCKS, RealTimeClock, SteppedClock
from gelloforce.control.follower.base import FaultReporting
from gelloforce.control.ipc import CommandServer, ControlEndpoints, TelemetryPublisher
from gelloforce.control.loop import LoopConfig, LoopSample, TeleopLoop
from gelloforce.control.realtime_setup import LOOP_PRIORITY, CpuLatencyRequest, holds_cpu_latency
from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
from gelloforce.control.rig import Rig, SimulatedRig

_Method = TypeVar("_Method", bound=Callable[..., object])

#: Where a handler runs: at the loop's next tick boundary (state changes between ticks),
#: or on the command thread itself (work that must not hold the loop: a robot recovery).
HandlerThread = Literal["loop", "command"]


def handles(
    command: type[msg.Command[object]], thread: HandlerThread = "loop"
) -> Callable[[_Method], _Method]:
    """Mark a :class:`ControlProcess` method as the handler of ``command``.

    The method takes the command and returns its reply (``command.reply_type``), or a
    Future of it for work the loop only starts (the recorder's writer finishes it).
    """

    def mark(method: _Method) -> _Method:
        method.__dict__["handles"] = (command, thread)
        return method

    return mark


def _handler_table(cls: type) -> dict[type[msg.Command[object]], tuple[str, HandlerThread]]:
    """Every ``@handles`` method of ``cls`` by its command; each command exactly once."""
    table: dict[type[msg.Command[object]], tuple[str, HandlerThread]] = {}
    for name in dir(cls):
        marked = getattr(getattr(cls, name), "handles", None)
        if marked is None:
            continue
        command, thread = marked
        if command in table:
            raise TypeError(f"{command.__name__} has two handlers: {table[command][0]}, {name}")
        table[command] = (name, thread)
    missing = sorted(c.__name__ for c in msg.COMMANDS.values() if c not in table)
    if missing:
        raise TypeError(f"no handler for {', '.join(missing)}")
    return table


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
    #: With the real-time clock: SCHED_FIFO for the loop's thread and the CPU wake-up
    #: latency request held while it runs (``control/realtime_setup.py``), best effort.
    realtime_setup: bool = False
    #: With the real-time set-up: the CPU wake-up latency request, auto or hold (held) or
    #: free (``control/realtime_setup.py:holds_cpu_latency``).
    cpu_latency: str = "auto"

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {sorted(CLOCKS)}")
        holds_cpu_latency(self.loop.rate_hz, self.cpu_latency)  # refuses an unknown choice
        if self.telemetry_every < 1:
            raise ValueError("telemetry_every must be >= 1")


def telemetry_message(
    sample: LoopSample,
    loop: TeleopLoop,
    *,
    measured_rate_hz: float,
    recording: bool,
    episode_steps: int,
    task: str | None,
    hand_target: np.ndarray | None = None,
    object_qpos: np.ndarray | None = None,
) -> msg.Telemetry:
    """The tick's sample as the telemetry message."""
    return msg.Telemetry(
        t_s=sample.t_s,
        tick=sample.tick,
        q_leader=sample.q_leader.tolist(),
        gripper_leader=sample.gripper_leader,
        q_follower=sample.q_follower.tolist(),
        gripper_follower=sample.gripper_follower,
        q_target=sample.q_target.tolist(),
        tau_ext=sample.tau_ext.tolist(),
        tau_ext_true=None if sample.tau_ext_true is None else sample.tau_ext_true.tolist(),
        leader_goal_current_ma=sample.leader_goal_current_ma.tolist(),
        leader_present_current_ma=sample.leader_present_current_ma.tolist(),
        tau_leader=sample.tau_leader.tolist(),
        engaged=sample.engaged,
        estop=sample.estop,
        fault=sample.fault,
        controller=sample.controller,
        k_f=sample.k_f,
        overruns=loop.clock.overruns,
        bus_errors=loop.bus_errors,
        stage_us={k: v * 1e6 for k, v in sample.stage_s.items()},
        measured_rate_hz=measured_rate_hz,
        recording=recording,
        episode_steps=episode_steps,
        task=task,
        hand_target=None if hand_target is None else hand_target.tolist(),
        object_qpos=None if object_qpos is None else object_qpos.tolist(),
    )


class ControlProcess:
    """Rig + loop + recorder + IPC, with a clean shutdown."""

    def __init__(
        self, rig: Rig, config: ControlProcessConfig, task_name: str | None, sim: bool
    ) -> None:
        self.rig = rig
        self.config = config
        self.task_name = task_name
        self.sim = sim
        self._sim_rig = rig if sim and isinstance(rig, SimulatedRig) else None
        if sim and self._sim_rig is None:
            raise TypeError(f"sim=True needs a simulated rig, got {type(rig).__name__}")
        clock: RealTimeClock | SteppedClock
        self._latency: CpuLatencyRequest | None = None
        if config.clock == "realtime" and config.realtime_setup:
            clock = RealTimeClock(config.loop.rate_hz, realtime_priority=LOOP_PRIORITY)
            if holds_cpu_latency(config.loop.rate_hz, config.cpu_latency):
                self._latency = CpuLatencyRequest(0)
        else:
            clock = CLOCKS[config.clock](config.loop.rate_hz)
        self.loop = TeleopLoop.for_rig(rig, config.loop, clock=clock)
        frames = rig if config.recording.cameras else None
        self.recorder = EpisodeRecorder(config.loop.rate_hz, config.recording, frames)
        self.loop.listeners.append(self.recorder.on_sample)
        self.publisher = TelemetryPublisher(config.endpoints.telemetry)
        self.loop.listeners.append(self._publish)
        self.server = CommandServer(
            config.endpoints.command, self._handle, keys_dir=config.endpoints.keys_dir
        )
        self._stop = threading.Event()
        self._tick_times: deque[float] = deque(maxlen=max(2, int(config.loop.rate_hz) + 1))
        self.measured_rate_hz = 0.0
        #: Each command's handler (``@handles``) and the thread it runs on.
        self._handlers = _HANDLERS

    # -- telemetry -------------------------------------------------------------------------
    def _publish(self, sample: LoopSample) -> None:
        # Achieved rate over the last second of ticks (ticks / elapsed), which is what the
        # operator's health view means by "loop rate"; averaging 1/dt would overstate it.
        self._tick_times.append(time.monotonic())
        if len(self._tick_times) >= 2:
            span = self._tick_times[-1] - self._tick_times[0]
            if span > 0:
                self.measured_rate_hz = (len(self._tick_times) - 1) / span
        if sample.tick % self.config.telemetry_every:
            return
        sim = self._sim_rig
        self.publisher.publish(
            telemetry_message(
                sample,
                self.loop,
                measured_rate_hz=self.measured_rate_hz,
                recording=self.recorder.recording,
                episode_steps=self.recorder.steps,
                task=self.task_name,
                hand_target=None if sim is None else sim.hand_target(),
                object_qpos=None if sim is None else sim.scene_qpos(),
            )
        )

    # -- commands ----------------------------------------------------------------------------
    @handles(msg.Status)
    def status(self, _: msg.Status | None = None) -> msg.ControlStatus:
        loop = self.loop
        return msg.ControlStatus(
            engaged=loop.engaged,
            estop=loop.safety.estopped,
            fault=loop.safety.fault,
            controller=loop.controller,
            k_f=loop.k_f,
            k_f_max=loop.config.k_f_max,
            k_f_safe_max=loop.config.k_f_limits.stable_max,
            passivity_guard=loop.config.passivity_guard,
            rate_hz=loop.config.rate_hz,
            overruns=loop.clock.overruns,
            bus_errors=loop.bus_errors,
            tick=loop.tick_count,
            bias_calibrated=loop.bias_calibrated,
            measured_rate_hz=self.measured_rate_hz,
            recording=self.recorder.recording,
            episode_steps=self.recorder.steps,
            recording_aborted=self.recorder.aborted,
            recording_dropped=self.recorder.dropped,
            recording_backlog=self.recorder.backlog,
            task=self.task_name,
            sim=self.sim,
            can_recover=loop.can_recover,
            bus=self.rig.bus.stats.as_dict(),
            compensation=loop.config.compensation,
            realtime=self.realtime_description(),
        )

    def realtime_description(self) -> str:
        """How the loop runs: its scheduling and the CPU wake-up latency request."""
        clock = self.loop.clock
        if not isinstance(clock, RealTimeClock):
            return "stepped clock"
        if not self.config.realtime_setup:
            return f"{clock.scheduling}; real-time set-up off"
        bus = getattr(self.rig.leader, "bus_scheduling", None)  # the bus process's, if any
        parts = [clock.scheduling] + ([f"bus process {bus}"] if bus else [])
        if self._latency is None:
            parts.append(f"CPU wake-up latency not requested ({self.config.cpu_latency})")
        else:
            parts.append(self._latency.describe())
        return "; ".join(parts)

    def _handle(self, command: msg.Command[object]) -> msg.Reply | msg.ControlStatus:
        """On the command thread: run the command's handler there, or hand it to the loop
        (and wait for what the loop only started)."""
        name, thread = self._handlers[type(command)]
        handler = getattr(self, name)
        timeout_s = msg.command_timeout_s(command)
        deadline = time.monotonic() + timeout_s
        result: msg.Reply | msg.ControlStatus | Future[msg.Reply]
        if thread == "command":  # it hands what must happen at a tick to the loop itself
            result = handler(command)
        else:
            result = self.loop.submit(lambda: handler(command), timeout_s, repr(command.command))
        if isinstance(result, Future):
            # The loop flipped the state at a tick boundary; the slow part (the writer
            # thread finishing a file) is waited for here, never on the loop's thread.
            try:
                done: msg.Reply = result.result(max(0.0, deadline - time.monotonic()))
            except FutureTimeout:
                raise TimeoutError(
                    f"the recorder did not complete {command.command!r} within "
                    f"{timeout_s:g} s; it goes on writing, and the episode appears when "
                    "it is done"
                ) from None
            return done
        reply = result
        return reply

    @handles(msg.Shutdown, thread="command")
    def _cmd_shutdown(self, _: msg.Shutdown) -> msg.Stopping:
        self._stop.set()
        return msg.Stopping(stopping=True)

    @handles(msg.Recover, thread="command")
    def _cmd_recover(self, _: msg.Recover) -> msg.Recovery:
        """The robot's error recovery, on the command thread, not the loop's: libfranka
        takes from a fraction of a second to seconds, during which the loop keeps
        ticking disengaged (the follower ignores commands until it is back)."""
        follower = self.rig.follower
        if not isinstance(follower, FaultReporting):
            raise RuntimeError(
                f"the {type(follower).__name__} follower has no faults to recover from"
            )
        follower.recover()
        self.loop.submit(self.loop.clear_follower_fault)
        return msg.Recovery(recovered=True, fault=self.loop.safety.fault)

    @handles(msg.Engage)
    def _cmd_engage(self, _: msg.Engage) -> msg.Engagement:
        self.loop.engage()
        return msg.Engagement(engaged=True)

    @handles(msg.Disengage)
    def _cmd_disengage(self, _: msg.Disengage) -> msg.Engagement:
        self.loop.disengage()
        return msg.Engagement(engaged=False)

    @handles(msg.Estop)
    def _cmd_estop(self, _: msg.Estop) -> msg.EstopLatch:
        self.loop.estop()
        return msg.EstopLatch(estop=True)

    @handles(msg.ClearEstop)
    def _cmd_clear_estop(self, _: msg.ClearEstop) -> msg.EstopLatch:
        self.loop.clear_estop()
        return msg.EstopLatch(estop=False)

    @handles(msg.SetController)
    def _cmd_set_controller(self, command: msg.SetController) -> msg.ControllerReply:
        self.loop.set_controller(command.name)
        return msg.ControllerReply(controller=self.loop.controller)

    @handles(msg.SetKf)
    def _cmd_set_kf(self, command: msg.SetKf) -> msg.GainReply:
        self.loop.set_kf(command.k_f)
        return msg.GainReply(k_f=self.loop.k_f)

    @handles(msg.SetCompensation, thread="command")
    def _cmd_set_compensation(self, command: msg.SetCompensation) -> msg.CompensationReply:
        """Prepared here (identifying the leader's model is the slow part), switched at a
        tick boundary."""
        if command.on:
            self.loop.prepare_compensation()
        self.loop.submit(lambda: self.loop.set_compensation(command.on))
        return msg.CompensationReply(compensation=self.loop.config.compensation)

    def _simulated(self, what: str) -> SimulatedRig:
        if self._sim_rig is None:
            raise RuntimeError(f"{what} needs the simulated rig")
        return self._sim_rig

    @handles(msg.SetHandTarget)
    def _cmd_set_hand_target(self, command: msg.SetHandTarget) -> msg.HandTargetReply:
        rig = self._simulated("set_hand_target (the simulated operator's hand)")
        q = np.asarray(command.q_rad, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError("q_rad must be 7 finite joint angles")
        if not np.isfinite(command.gripper):  # np.clip keeps NaN: the hand would chase it
            raise ValueError(
                f"gripper must be a finite fraction in [0, 1], got {command.gripper!r}"
            )
        rig.set_hand_target(q, float(np.clip(command.gripper, 0.0, 1.0)))
        return msg.HandTargetReply(hand_target=q.tolist())

    @handles(msg.ResetTask)
    def _cmd_reset_task(self, command: msg.ResetTask) -> msg.TaskReset:
        rig = self._simulated("reset_task (reset real tasks by hand)")
        if self.loop.engaged:
            raise RuntimeError("disengage before resetting the task")
        return msg.TaskReset(seed=int(rig.reset(command.seed)))

    @handles(msg.StartEpisode, thread="command")
    def _cmd_start_episode(self, command: msg.StartEpisode) -> Future[msg.EpisodeOpened]:
        """On the command thread: the out_dir's checks (filesystem calls: resolving
        symlinks may wait on a slow or network disk) and the calibration's text; at a
        tick boundary, on the loop's thread, only what the loop runs there and then."""
        metadata = dict(command.metadata)
        # ``record_images: false`` records this episode without the cameras.
        images = bool(metadata.pop("record_images", True))
        out_dir = self._confined(command.out_dir)
        calibration = self.rig.calibration.to_toml()

        def at_tick() -> Future[Path]:
            meta = {
                "task": self.task_name,
                "rate_hz": self.config.loop.rate_hz,
                "seed": self.rig.seed,
                "calibration": calibration,
                **metadata,
                # What the loop runs, never what a caller says it should run.
                "sim": self.sim,
                "controller": self.loop.controller,
                "k_f": self.loop.k_f,
                "compensation": self.loop.config.compensation,
            }
            return self.recorder.request_start(out_dir, meta, images=images)

        opened = self.loop.submit(at_tick, msg.command_timeout_s(command), repr(command.command))
        return _mapped(opened, lambda path: msg.EpisodeOpened(path=str(path)))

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

    @handles(msg.StopEpisode)
    def _cmd_stop_episode(self, command: msg.StopEpisode) -> Future[msg.EpisodeWritten]:
        success = command.success
        if success is None and self._sim_rig is not None:
            success = self._sim_rig.task_success()  # the scene as it is at this tick
        written = self.recorder.request_stop(success)
        return _mapped(written, lambda done: msg.EpisodeWritten(**done))

    @handles(msg.DiscardEpisode)
    def _cmd_discard_episode(self, _: msg.DiscardEpisode) -> Future[msg.EpisodeDiscarded]:
        gone = self.recorder.request_discard()
        return _mapped(gone, lambda _: msg.EpisodeDiscarded(discarded=True))

    # -- life cycle ----------------------------------------------------------------------------
    def request_stop(self, *_: object) -> None:
        self._stop.set()

    def run(self, max_ticks: int | None = None, ready: Callable[[], None] | None = None) -> None:
        self.server.start()
        if ready is not None:
            ready()
        if self._latency is not None and not self._latency.open():
            warnings.warn(
                f"{self._latency.describe()}; the loop runs with the CPUs free to idle "
                "(see docs/control.md, 'real-time set-up')",
                stacklevel=2,
            )
        try:
            self.loop.run(self._stop.is_set, max_ticks=max_ticks)
        finally:
            if self._latency is not None:
                self._latency.close()
            self.close()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)

    def close(self) -> None:
        self.server.stop()
        self.recorder.close()
        try:
            self.rig.close()
        finally:
            self.publisher.close()


_Source = TypeVar("_Source")
_Result = TypeVar("_Result")


def _mapped(future: Future[_Source], fn: Callable[[_Source], _Result]) -> Future[_Result]:
    """A future of ``fn(result)`` (``fn`` runs on the thread that completes ``future``)."""
    out: Future[_Result] = Future()

    def relay(done: Future[_Source]) -> None:
        error = done.exception()
        if error is not None:
            out.set_exception(error)
        else:
            out.set_result(fn(done.result()))

    future.add_done_callback(relay)
    return out


#: ControlProcess's handlers, checked once at import: every command has exactly one.
_HANDLERS = _handler_table(ControlProcess)
