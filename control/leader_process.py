"""The GELLO's bus in a process of its own: the loop's thread never shares a GIL with it.

Why a process and not only a thread (``control/threaded_leader.py``): a bus thread takes
the serial round trip off the tick's critical path, but it still runs the SDK's packet
building, CRC and parsing in Python, under the loop's GIL. Measured at 500 Hz on the
2-core machine, the ticks that came late were ticks whose own work had stretched: the
simulation step 0.3 -> 1-1.7 ms, the wait for the bus thread's result 0.5 -> 0.6-1.4 ms.
Both are the main thread waiting for the GIL, held by the bus thread, itself waiting for
a core while the GELLO's side runs (a GIL holder that is descheduled makes every other
thread of its process wait with it). In a process of its own the bus has its own GIL;
the loop and the bus meet only in shared memory.

:class:`ProcessLeader` keeps the :class:`~gelloforce.control.leader.Leader` protocol and
the :class:`ThreadedLeader`'s timing (one tick ahead):

* ``command_torque`` / ``zero_torque`` compute the goal currents in the caller
  (:class:`~gelloforce.control.leader.CurrentUnits`, sent by the bus process at
  connect, so the loop records exactly what is sent), publish them in a seqlocked
  vector and wake the bus process through a pipe; it writes them at once and then reads
  the arm's next state, while the loop sleeps;
* ``read`` returns the state that read produced, waiting for it at most ``wait_s`` (a
  select on a second pipe: a syscall, no lock); later than that, the previous state
  (counted in ``stale_reads``);
* a bus failure in the process comes back as the same :class:`DynamixelError` (servo,
  operation, detail) from the next ``read``, so the loop's watchdog and fault handling
  are unchanged; a bus process that died is a ``DynamixelError`` too (the loop zeroes
  what it can and reports the fault, the servos' Bus Watchdog does the rest).

The shared block is the robot process's (``control/follower/shm_channel.py``); the bus
process is a fresh interpreter (``python -m gelloforce.control.leader_process``), as the
FR3's robot process is.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, cast

import numpy as np

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.dynamixel.bus import BusStats
from gelloforce.control.dynamixel.constants import GELLO_BAUD_BPS
from gelloforce.control.dynamixel.errors import DynamixelError
from gelloforce.control.follower.shm_channel import Layout, SharedBlock
from gelloforce.control.leader import CurrentUnits, GelloLeader, LeaderConfig, LeaderState

#: How long ``read`` waits for the bus process's cycle (s): it was started right after
#: the previous tick's feedback, so normally it finished during the loop's sleep.
DEFAULT_WAIT_S = 0.0005
#: No completed bus cycle for this long is a bus failure (s): the servos' Bus Watchdog
#: (100 ms by default) would have dropped their current by then anyway.
DEFAULT_STALE_AFTER_S = 0.1
#: How long ``connect`` waits for the bus process to find the servos.
CONNECT_TIMEOUT_S = 20.0

# Bus process -> loop: one seqlocked vector per cycle (the cycle's number, whether it
# succeeded, when the state was read, how long the SYNC_WRITE and the sync read took).
# Then the bus's own counters (control/dynamixel/bus.py:BusStats), for the status.
DONE, OK, T_S, WRITE_S, READ_S, TRANSACTIONS, RETRIES, FAILURES = range(8)
_HEAD = 8
DOF = 7


def _state_layout(n_servos: int) -> tuple[int, int, int, int, int]:
    """Offsets of q, dq, gripper, current and the total size of the state vector."""
    q = _HEAD
    dq = q + DOF
    gripper = dq + DOF
    current = gripper + 1
    return q, dq, gripper, current, current + n_servos


# Loop -> bus process: [request number, Goal Current register values...].
REQUEST = 0
# int64 words: STATUS, PID written by the bus process; STOP by the loop.
STATUS, PID, STOP = 0, 1, 2
STARTING, RUNNING, FAILED, STOPPED = 0, 1, 2, 3


@dataclass(frozen=True)
class BusProcessSettings:
    """What the bus process needs; plain values, passed once as JSON."""

    port: str
    baud_rate: int
    block_name: str
    calibration: dict[str, object]
    config: dict[str, Any] = field(default_factory=dict)
    """``LeaderConfig``'s keyword arguments (checked by it)."""
    read_block_s: float | None = None
    wake_fd: int = -1  # the loop writes a byte here after each new request
    done_fd: int = -1  # the bus process writes a byte here after each cycle
    realtime_priority: int | None = None

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> BusProcessSettings:
        return cls(**json.loads(text))


def calibration_to_dict(calibration: GelloCalibration) -> dict[str, object]:
    return asdict(calibration)


def calibration_from_dict(raw: Mapping[str, object]) -> GelloCalibration:
    # ``GelloCalibration``'s keyword arguments, as JSON gave them (it checks them).
    fields: dict[str, Any] = {
        key: tuple(value) if isinstance(value, list) else value
        for key, value in raw.items()
        if key != "extra"
    }
    extra = cast("Mapping[str, object]", raw.get("extra") or {})
    return GelloCalibration(**fields, extra=dict(extra))


def _error_to_text(exc: DynamixelError, stats: Mapping[str, object] | None = None) -> str:
    """A bus failure as the loop's side rebuilds it, with the bus's counters then."""
    return json.dumps(
        {
            "servo_id": exc.servo_id,
            "operation": exc.operation,
            "detail": exc.detail,
            "stats": stats or {},
        }
    )


def _error_from_text(text: str, fallback: str) -> DynamixelError:
    try:
        raw = json.loads(text)
        return DynamixelError(raw["servo_id"], raw["operation"], raw["detail"])
    except (ValueError, KeyError, TypeError):
        return DynamixelError(None, "read", text or fallback)


@dataclass
class BusProcessStats:
    """The bus process's :class:`~gelloforce.control.dynamixel.bus.BusStats`, as the loop
    last saw them: totals from every cycle, the per-class and per-servo detail from the
    newest failure's report."""

    transactions: int = 0
    retries: int = 0
    failure_count: int = 0
    detail: dict[str, object] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return {
            "transactions": self.transactions,
            "retries": self.retries,
            "failures": self.detail.get("failures", {}),
            "retries_by_id": self.detail.get("retries_by_id", {}),
            "failures_by_id": self.detail.get("failures_by_id", {}),
            "process": True,
        }

    @property
    def errors(self) -> int:
        return self.failure_count


class ProcessLeader:
    """A GELLO whose SYNC_WRITE + sync read run in a process of its own.

    It is also the control process's view of that bus (``stats``, ``close``), where a
    rig would otherwise hold the :class:`DynamixelBus` itself.
    """

    def __init__(
        self,
        port: str,
        calibration: GelloCalibration,
        config: LeaderConfig | None = None,
        baud_rate: int = GELLO_BAUD_BPS,
        read_block_s: float | None = None,
        wait_s: float = DEFAULT_WAIT_S,
        realtime_priority: int | None = None,
        stale_after_s: float = DEFAULT_STALE_AFTER_S,
    ) -> None:
        if wait_s < 0 or stale_after_s <= 0:
            raise ValueError("wait_s must be >= 0 and stale_after_s > 0")
        self.port = port
        self.calibration = calibration
        self.config = config or LeaderConfig()
        self.baud_rate = baud_rate
        self.read_block_s = read_block_s
        self.wait_s = wait_s
        self.realtime_priority = realtime_priority
        self.dof = DOF
        self.ids = calibration.all_ids
        #: Ticks whose ``read`` returned the previous state (the bus process was not done).
        self.stale_reads = 0
        self.units: CurrentUnits | None = None
        self._layout = _state_layout(len(self.ids))
        self._block: SharedBlock | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._wake_w: int | None = None
        self._done_r: int | None = None
        self._requested = 0
        self._latest: LeaderState | None = None
        self._latest_at = 0.0
        self._seen_done = 0
        #: No completed bus cycle for this long is a bus failure (s).
        self.stale_after_s = stale_after_s
        self._done_poll = select.poll()
        #: Cycles the bus process completed, and the newest one's SYNC_WRITE and sync read
        #: durations (s), timed where they ran: the bus's own figures, not the loop's wait.
        self.cycles = 0
        self.last_write_s = 0.0
        self.last_read_s = 0.0
        self.stats = BusProcessStats()
        #: How the bus process is scheduled ("SCHED_FIFO 55", or why not), for the status.
        self.bus_scheduling = "normal"

    @property
    def connected(self) -> bool:
        return self._process is not None

    # -- lifecycle -------------------------------------------------------------------
    def connect(self) -> None:
        """Start the bus process; it connects the GELLO and takes a first reading."""
        if self._process is not None:
            return
        block = SharedBlock(Layout(state=self._layout[-1], target=1 + len(self.ids), text=4096))
        try:
            wake_r, wake_w = os.pipe()
        except OSError:
            block.close()
            raise
        try:
            done_r, done_w = os.pipe()
        except OSError:
            os.close(wake_r)
            os.close(wake_w)
            block.close()
            raise
        os.set_blocking(wake_w, False)  # a full pipe means the process has work already
        os.set_blocking(done_r, False)
        settings = BusProcessSettings(
            port=self.port,
            baud_rate=self.baud_rate,
            block_name=block.name,
            calibration=calibration_to_dict(self.calibration),
            config=asdict(self.config),
            read_block_s=self.read_block_s,
            wake_fd=wake_r,
            done_fd=done_w,
            realtime_priority=self.realtime_priority,
        )
        try:
            process = subprocess.Popen(
                [sys.executable, "-m", "gelloforce.control.leader_process", settings.to_json()],
                pass_fds=(wake_r, done_w),
                stdin=subprocess.DEVNULL,
            )
        except OSError:
            for fd in (wake_r, wake_w, done_r, done_w):
                os.close(fd)
            block.close()
            raise
        os.close(wake_r)
        os.close(done_w)
        self._block, self._process = block, process
        self._wake_w, self._done_r = wake_w, done_r
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while block.words[STATUS] == STARTING:
            if process.poll() is not None or time.monotonic() > deadline:
                break
            time.sleep(0.005)
        if block.words[STATUS] != RUNNING:
            text = block.read_text()
            code = process.poll()
            self._shutdown(timeout_s=1.0)
            raise _error_from_text(
                text,
                f"the GELLO's bus process on {self.port} "
                + ("did not start in time" if code is None else f"ended (exit code {code})"),
            )
        try:
            hello = json.loads(block.read_text())
            self.units = CurrentUnits.from_json(hello["units"])
            self.bus_scheduling = str(hello.get("scheduling", "normal"))
            self._latest = self._state_from(block.state.read(timeout_s=1.0)[0])
        except (ValueError, KeyError, TypeError, TimeoutError) as exc:
            self._shutdown(timeout_s=1.0)
            raise DynamixelError(
                None, "connect", f"the GELLO's bus process on {self.port} sent no state ({exc})"
            ) from None
        self._requested = self._seen_done = 0
        self._latest_at = time.monotonic()
        self._done_poll = select.poll()
        self._done_poll.register(done_r, select.POLLIN)

    def disconnect(self) -> None:
        """Stop the bus process: it zeroes the goal currents and releases the GELLO."""
        self._shutdown(timeout_s=2.0)

    def close(self) -> None:
        """The bus's ``close`` (a rig closes its bus after the leader): idempotent."""
        self._shutdown(timeout_s=2.0)

    def _shutdown(self, timeout_s: float) -> None:
        process, self._process = self._process, None
        if process is not None and self._block is not None:
            self._block.words[STOP] = 1
            self._wake()
            try:
                process.wait(timeout_s)
            except subprocess.TimeoutExpired:  # stuck on a bus that stopped answering
                process.kill()
                process.wait(2.0)
        for name in ("_wake_w", "_done_r"):
            fd = getattr(self, name)
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
                setattr(self, name, None)
        if self._block is not None:
            self._block.close()
            self._block = None

    # -- the Leader protocol ---------------------------------------------------------------
    def read(self) -> LeaderState:
        """The newest state the bus process read (waits <= ``wait_s`` for the cycle the
        last command started).

        Every cycle the process completed counts, not only the one asked for last: a bus
        slower than the loop's period (a 16 ms USB latency timer, a low baud rate) then
        gives states a few periods old, counted in ``stale_reads``, never a frozen one;
        and a cycle's failure is raised whichever cycle it was. No completed cycle for
        ``stale_after_s`` is a bus failure, so the loop's watchdog trips as it would on
        a silent servo.
        """
        block, process = self._block, self._process
        if block is None or process is None or self._latest is None:
            raise DynamixelError(None, "read", "the leader is not connected")
        self._drain_done()  # bytes of cycles whose state the loop did not wait for
        state = self._newest(block)
        deadline = time.monotonic() + self.wait_s
        while (state is None or state[DONE] < self._requested) and self._wait_done(deadline):
            state = self._newest(block)
        if state is not None and int(state[DONE]) > self._seen_done:
            self._take(block, state)  # raises the cycle's bus error, if it failed
        if state is None or state[DONE] < self._requested:
            if process.poll() is not None:
                raise DynamixelError(
                    None,
                    "read",
                    f"the GELLO's bus process for {self.port} ended "
                    f"(exit code {process.returncode})",
                )
            age_s = time.monotonic() - self._latest_at
            if age_s > self.stale_after_s:
                raise DynamixelError(
                    None,
                    "read",
                    f"the GELLO's bus process for {self.port} completed no cycle for "
                    f"{age_s * 1e3:.0f} ms (limit {self.stale_after_s * 1e3:.0f} ms)",
                )
            self.stale_reads += 1
        return self._latest

    def _take(self, block: SharedBlock, state: np.ndarray) -> None:
        """Adopt a newly completed cycle: its state, its timings and the bus's counters."""
        self._seen_done = int(state[DONE])
        self._latest_at = time.monotonic()
        self.cycles += 1
        self.last_write_s, self.last_read_s = float(state[WRITE_S]), float(state[READ_S])
        stats = self.stats
        stats.transactions, stats.retries = int(state[TRANSACTIONS]), int(state[RETRIES])
        stats.failure_count = int(state[FAILURES])
        if not state[OK]:
            text = block.read_text()  # written before the state; a later failure's at worst
            with contextlib.suppress(ValueError, TypeError, AttributeError):
                stats.detail = dict(json.loads(text).get("stats") or {})
            raise _error_from_text(text, "the bus process's cycle failed")
        self._latest = self._state_from(state)

    def command_torque(self, tau_nm: np.ndarray) -> np.ndarray:
        """Hand the goal currents for ``tau_nm`` to the bus process; returns them (mA)."""
        units = self._require_units()
        raw = units.goal_current_raw(tau_nm)
        self._post(raw)
        return units.goal_current_ma(raw)

    def zero_torque(self) -> None:
        self._post(np.zeros(len(self.ids), dtype=int))

    def max_torque_nm(self) -> np.ndarray:
        return self._require_units().max_torque_nm()

    # -- shared memory ---------------------------------------------------------------------
    def _require_units(self) -> CurrentUnits:
        if self.units is None:
            raise DynamixelError(None, "command", "the leader is not connected")
        return self.units

    def _post(self, raw: np.ndarray) -> None:
        block = self._block
        if block is None:
            raise DynamixelError(None, "write", "the leader is not connected")
        self._requested += 1
        block.target.write(np.concatenate(([float(self._requested)], raw.astype(float))))
        self._wake()

    def _wake(self) -> None:
        if self._wake_w is not None:
            with contextlib.suppress(BlockingIOError, BrokenPipeError):
                os.write(self._wake_w, b"w")

    def _drain_done(self) -> None:
        if self._done_r is not None:
            with contextlib.suppress(BlockingIOError):
                os.read(self._done_r, 4096)

    def _wait_done(self, deadline: float) -> bool:
        """Wait for the bus process's next "cycle done" byte; False once past ``deadline``."""
        remaining = deadline - time.monotonic()
        if self._done_r is None or remaining <= 0:
            return False
        # select, not poll: poll's timeout is whole milliseconds, twice this wait; select
        # takes microseconds. poll only for a descriptor past select's FD_SETSIZE.
        if self._done_r < 1024:
            ready = bool(select.select([self._done_r], [], [], remaining)[0])
        else:
            ready = bool(self._done_poll.poll(max(1, math.ceil(remaining * 1e3))))
        if not ready:
            return False
        self._drain_done()
        return True

    @staticmethod
    def _newest(block: SharedBlock) -> np.ndarray | None:
        """The published state, or None while the bus process is writing it (never spins:
        a FIFO loop spinning on its core could keep a preempted writer from finishing)."""
        got = block.state.try_read()
        return None if got is None else got[0]

    def _state_from(self, state: np.ndarray) -> LeaderState:
        q, dq, gripper, current, end = self._layout
        return LeaderState(
            q_rad=state[q:dq].copy(),
            dq_rad_s=state[dq:gripper].copy(),
            gripper=float(state[gripper]),
            current_ma=state[current:end].copy(),
            time_s=float(state[T_S]),
        )


# ------------------------------------------------------------------ the bus process
def _pack_state(
    done: int,
    ok: bool,
    state: LeaderState | None,
    size: int,
    times: tuple[float, float],
    stats: BusStats,
) -> np.ndarray:
    out = np.zeros(size)
    out[DONE], out[OK] = done, float(ok)
    out[WRITE_S], out[READ_S] = times
    out[TRANSACTIONS], out[RETRIES], out[FAILURES] = stats.transactions, stats.retries, stats.errors
    if state is not None:
        q, dq, gripper, current, end = _state_layout(size - _HEAD - 2 * DOF - 1)
        out[T_S] = state.time_s
        out[q:dq], out[dq:gripper] = state.q_rad, state.dq_rad_s
        out[gripper], out[current:end] = state.gripper, state.current_ma
    return out


def run(settings: BusProcessSettings) -> int:
    """Process entry point: connect the GELLO, then serve write+read cycles until STOP."""
    from gelloforce.control.clock import request_realtime_priority
    from gelloforce.control.dynamixel.bus import READ_BLOCK_S, DynamixelBus

    calibration = calibration_from_dict(settings.calibration)
    n = len(calibration.all_ids)
    size = _state_layout(n)[-1]
    block = SharedBlock(Layout(state=size, target=1 + n, text=4096), name=settings.block_name)
    block.words[PID] = os.getpid()
    # The control process stops this one (STOP, or its end of the pipe closing) after its
    # last tick: a Ctrl-C sent to the whole process group must not end the bus first, and
    # a SIGTERM still ends it through the same orderly path (zero current, torque off).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: block.words.__setitem__(STOP, 1))
    scheduling = "normal"
    if settings.realtime_priority is not None:
        granted = request_realtime_priority(settings.realtime_priority)
        scheduling = (
            f"SCHED_FIFO {settings.realtime_priority}"
            if granted
            else f"normal (SCHED_FIFO {settings.realtime_priority} refused)"
        )
    block_s = READ_BLOCK_S if settings.read_block_s is None else settings.read_block_s
    try:
        bus = DynamixelBus.open(settings.port, settings.baud_rate, read_block_s=block_s)
    except (DynamixelError, OSError) as exc:
        block.write_text(str(exc))
        block.words[STATUS] = FAILED
        return 1
    leader = GelloLeader(bus, calibration, LeaderConfig(**settings.config))
    try:
        leader.connect()
        first = leader.read()
    except DynamixelError as exc:
        block.write_text(_error_to_text(exc))
        block.words[STATUS] = FAILED
        bus.close()
        return 1
    block.state.write(_pack_state(0, True, first, size, (0.0, 0.0), bus.stats))
    block.write_text(
        json.dumps({"units": leader.current_units().to_json(), "scheduling": scheduling})
    )
    block.words[STATUS] = RUNNING
    try:
        _serve(settings, block, leader, size)
    finally:
        with contextlib.suppress(DynamixelError):
            leader.disconnect()
        bus.close()
        block.words[STATUS] = STOPPED
        block.close()
    return 0


def _serve(
    settings: BusProcessSettings, block: SharedBlock, leader: GelloLeader, size: int
) -> None:
    done = 0
    stats = leader.bus.stats
    parent = os.getppid()
    os.set_blocking(settings.done_fd, False)  # a loop that stopped reading never blocks us
    wake = select.poll()
    wake.register(settings.wake_fd, select.POLLIN)
    while not block.words[STOP]:
        if wake.poll(100):
            with contextlib.suppress(BlockingIOError):
                if not os.read(settings.wake_fd, 4096):
                    return  # the loop's end of the pipe closed: it is gone
        elif os.getppid() != parent:
            return  # orphaned: the control process died without stopping us
        request = block.target.try_read()
        if request is None or int(request[0][REQUEST]) <= done:
            continue
        values = request[0]
        done = int(values[REQUEST])
        t0 = time.perf_counter()
        t1 = t0
        try:
            leader.write_goal_current_raw(values[1:].astype(int))
            t1 = time.perf_counter()
            state = leader.read()
        except DynamixelError as exc:
            block.write_text(_error_to_text(exc, stats.as_dict()))
            block.state.write(_pack_state(done, False, None, size, (t1 - t0, 0.0), stats))
        else:
            times = (t1 - t0, time.perf_counter() - t1)
            block.state.write(_pack_state(done, True, state, size, times, stats))
        with contextlib.suppress(BlockingIOError, BrokenPipeError):
            os.write(settings.done_fd, b"d")


if __name__ == "__main__":
    sys.exit(run(BusProcessSettings.from_json(sys.argv[1])))
