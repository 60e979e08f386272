"""Keep the control process alive, report its health, and serialise commands to it.

The web process starts ``gelloforce control --sim`` as a child, waits for its
``control ready`` line, drains its output into ``data_dir/control.log`` (an undrained
pipe would eventually block the control process on a write) and restarts it with
exponential backoff if it dies. Nothing in here ever waits on the control loop: commands
go through a REQ socket with a timeout, and telemetry arrives on a PUB socket.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TypedDict, TypeVar

from gelloforce.control.ipc import ControlClient
from gelloforce.control.messages import Command, ControlStatus, Status
from gelloforce.control.parent_death import die_with_parent

log = logging.getLogger(__name__)

R = TypeVar("R")

READY_LINE = "control ready"
#: How a failed status poll reads in ``last_error`` (cleared by the next answer).
STATUS_ERROR_PREFIX = "status: "


class RigHealth(TypedDict):
    """:meth:`ControlSupervisor.health` as plain JSON values (the API's ``Health``)."""

    state: str
    description: str
    pid: int | None
    restarts: int
    last_exit_code: int | None
    last_error: str | None
    status_age_s: float | None
    status: dict[str, object] | None
    """The latest ``ControlStatus`` as its wire dict, while the process is ready."""
    events: list[dict[str, object]]
    degraded: list[str]
    slow_loop: str | None


class RigOffline(RuntimeError):
    """The control process is not running (disabled, starting or restarting)."""


@dataclass(frozen=True)
class SupervisorConfig:
    """How to start the control process and how patiently to restart it."""

    command_endpoint: str
    telemetry_endpoint: str
    data_dir: Path
    task: str = "nut_assembly"
    cameras: str = ""
    """``--cameras`` of the control process (what it records); empty records none."""
    rig_args: tuple[str, ...] = ()
    """``gelloforce control`` arguments of a real rig (Settings.control_rig); empty: sim."""
    ready_timeout_s: float = 60.0
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 10.0
    stable_after_s: float = 30.0
    """A run this long resets the backoff."""
    status_period_s: float = 0.5
    stop_timeout_s: float = 5.0
    episodes_dir: Path | None = None
    """Where the control process records: after it died, the recordings it left as
    ``.partial`` are salvaged (episode/salvage.py) before the next one starts."""

    def __post_init__(self) -> None:
        if self.backoff_initial_s <= 0 or self.backoff_max_s < self.backoff_initial_s:
            raise ValueError("need 0 < backoff_initial_s <= backoff_max_s")
        if self.ready_timeout_s <= 0 or self.status_period_s <= 0:
            raise ValueError("timeouts and periods must be > 0")

    def argv(self) -> list[str]:
        return [
            sys.executable, "-m", "gelloforce.app.cli", "control",
            *(self.rig_args or ("--sim",)),
            "--task", self.task,
            "--command", self.command_endpoint,
            "--telemetry", self.telemetry_endpoint,
            "--data-dir", str(self.data_dir),
        ] + (["--cameras", self.cameras] if self.cameras else [])  # fmt: skip


class ControlSupervisor:
    """Owner of the control child process and of the command clients that talk to it:
    one for every command, one more for the urgent ones (:attr:`Command.urgent`: the
    e-stop, disengage, status), so that an e-stop pressed while an episode is being
    written out is not queued behind that request (a REQ socket holds one at a time)."""

    def __init__(
        self, config: SupervisorConfig, client_factory: Callable[[], ControlClient] | None = None
    ) -> None:
        self.config = config
        self._client_factory = client_factory
        #: By urgency (Command.urgent): each client with the lock that serialises it.
        self._clients: dict[bool, ControlClient | None] = {False: None, True: None}
        self._client_locks = {False: threading.Lock(), True: threading.Lock()}
        self._proc: subprocess.Popen[str] | None = None
        self._stop = threading.Event()
        self._state = "stopped"
        self.restarts = 0
        self.last_exit_code: int | None = None
        self.last_error: str | None = None
        self.last_status: ControlStatus | None = None
        self.last_status_at: float | None = None
        #: The process that answered :attr:`last_status`: after a restart the dead one's
        #: last answer must not pass for the new one's (health shows a status only from
        #: the process now running; see :meth:`_ready_status`).
        self._status_of: subprocess.Popen[str] | None = None
        self.ready_at: float | None = None
        """When the running process became ready (its study restored)."""
        self.events: list[tuple[float, str]] = []
        self.log_write_failures = 0
        """Lines of the child's output that could not be written to control.log."""
        self.log_failure: str | None = None
        """Why control.log cannot be written now (None: it can)."""
        self.on_ready: list[Callable[[], object]] = []
        """Called (in the supervisor thread) each time the control process reports ready."""
        self._threads: list[threading.Thread] = []
        self._keeper: threading.Thread | None = None

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> None:
        self._stop.clear()
        for target, name in (
            (self._keep_alive, "control-supervisor"),
            (self._poll_status, "control-status"),
        ):
            thread = threading.Thread(target=target, name=name, daemon=True)
            if target == self._keep_alive:
                self._keeper = thread
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        """SIGTERM the control process (it exits cleanly), SIGKILL if it does not."""
        self._stop.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(self.config.stop_timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for thread in self._threads:
            thread.join(self.config.stop_timeout_s)
        self._threads.clear()
        self._close_clients()
        self._state = "stopped"

    @property
    def pid(self) -> int | None:
        proc = self._proc
        return proc.pid if proc is not None and proc.poll() is None else None

    @property
    def state(self) -> str:
        return self._state

    def _event(self, text: str) -> None:
        log.info("control: %s", text)
        self.events.append((time.time(), text))
        del self.events[:-50]

    def _keep_alive(self) -> None:
        backoff = self.config.backoff_initial_s
        log_path = self.config.data_dir / "control.log"
        log_path.parent.mkdir(parents=True, exist_ok=True)
        while not self._stop.is_set():
            started = time.monotonic()
            self._state = "starting"
            ok = self._spawn_and_wait(log_path)
            if ok:
                # "restoring" until every on_ready callback ran: only this thread may
                # command the rig meanwhile, so nobody engages it on the process's default
                # controller before the study's is back.
                self._state = "restoring"
                self._event(f"ready (pid {self._proc.pid if self._proc else '?'})")
                for callback in list(self.on_ready):
                    try:
                        callback()
                    except Exception:
                        log.exception("on_ready callback failed")
                self.ready_at = time.time()
                self._state = "ready"
                proc = self._proc
                if proc is not None:
                    self.last_exit_code = proc.wait()
            if self._stop.is_set():
                return
            self._close_clients()
            self._state = "restarting"
            self.restarts += 1
            self._event(
                f"control process exited (code {self.last_exit_code}); restarting in {backoff:.1f} s"
            )
            self._salvage()
            if time.monotonic() - started >= self.config.stable_after_s:
                backoff = self.config.backoff_initial_s
            if self._stop.wait(backoff):
                return
            backoff = min(backoff * 2, self.config.backoff_max_s)

    def _salvage(self) -> None:
        """The dead process's unfinished recordings become episodes marked interrupted
        (nothing else writes there until the next process starts)."""
        if self.config.episodes_dir is None:
            return
        from gelloforce.episode.salvage import salvage_folder

        try:
            for result in salvage_folder(self.config.episodes_dir):
                self._event(f"interrupted recording: {result.describe()}")
        except Exception:  # a salvage must never keep the rig from restarting
            log.exception("salvaging interrupted recordings failed")

    def _spawn_and_wait(self, log_path: Path) -> bool:
        from gelloforce.app.web.child_env import child_env

        env = child_env()  # no secrets of the web process (GELLOFORCE_*)
        env.setdefault("MUJOCO_GL", "egl")  # recorded cameras render offscreen, display or not
        try:
            proc = subprocess.Popen(
                self.config.argv(),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                env=env,
                # SIGTERM when the web process dies, so no orphan holds the ports.
                preexec_fn=functools.partial(die_with_parent, signal.SIGTERM, os.getpid()),
            )
        except OSError as exc:
            self.last_error = f"could not start control process: {exc}"
            self._event(self.last_error)
            return False
        self._proc = proc
        ready = threading.Event()
        threading.Thread(
            target=self._drain, args=(proc, log_path, ready), name="control-log", daemon=True
        ).start()
        deadline = time.monotonic() + self.config.ready_timeout_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if ready.wait(0.1):
                self.last_error = None
                return True
            if proc.poll() is not None:
                self.last_exit_code = proc.returncode
                self.last_error = f"control process exited with code {proc.returncode} before it was ready (see control.log)"
                self._event(self.last_error)
                return False
        self.last_error = "control process did not report ready in time; killing it"
        self._event(self.last_error)
        proc.kill()
        self.last_exit_code = proc.wait()
        return False

    def _drain(self, proc: subprocess.Popen[str], log_path: Path, ready: threading.Event) -> None:
        """Copy the child's output into ``control.log`` for as long as the child lives.

        The pipe is read whatever happens to the log: a child whose pipe nobody reads
        blocks in its next write, loop included, which is how a full disk once froze the
        rig for good. A write that fails is counted and reported in :meth:`health`
        (``degraded``, naming the file and the free space), the line is dropped, and the
        next line tries again, so freeing space brings the log back with no restart.
        """
        stdout = proc.stdout
        if stdout is None:
            return
        log_file: IO[str] | None = None
        try:
            for line in stdout:
                if line.startswith(READY_LINE):
                    ready.set()
                try:
                    if log_file is None:
                        log_file = log_path.open("a")
                    log_file.write(line)
                    log_file.flush()
                except OSError as exc:
                    self.log_write_failures += 1
                    if self.log_failure is None:
                        self._event(f"control.log cannot be written: {exc.strerror or exc}")
                    self.log_failure = _disk_problem(log_path, exc)
                    if log_file is not None:
                        with contextlib.suppress(OSError):
                            log_file.close()
                        log_file = None
                    continue
                if self.log_failure is not None:
                    self.log_failure = None
                    self._event("control.log is written again")
        finally:
            if log_file is not None:
                with contextlib.suppress(OSError):
                    log_file.close()

    # -- commands -------------------------------------------------------------------------
    def _close_clients(self) -> None:
        for urgent, lock in self._client_locks.items():
            with lock:
                client, self._clients[urgent] = self._clients[urgent], None
                if client is not None:
                    with contextlib.suppress(Exception):  # best effort on a dropped socket
                        client.close()

    def call(self, command: Command[R], timeout_s: float | None = None) -> R:
        """Send ``command`` and return its typed reply, one request at a time per client
        (REQ sockets are strict); an urgent command goes over its own client.

        ``timeout_s`` replaces the client's timeout for this call; a command that may
        take longer declares it itself (``Command.timeout_s``), which the client honours.

        Raises:
            RigOffline: no control process is serving.
            control.ipc.ControlError / ControlTimeout: refused or unanswered.
        """
        restoring = self._state == "restoring" and threading.current_thread() is self._keeper
        if self._client_factory is None or not (self._state == "ready" or restoring):
            raise RigOffline(f"the rig is offline ({self.describe_state()})")
        urgent = type(command).urgent
        with self._client_locks[urgent]:
            client = self._clients[urgent]
            if client is None:
                client = self._clients[urgent] = self._client_factory()
            if timeout_s is None:
                return client.request(command)
            saved, client.timeout_s = client.timeout_s, timeout_s
            try:
                return client.request(command)
            finally:
                client.timeout_s = saved

    def describe_state(self) -> str:
        if self._client_factory is None:
            return "control process not started (start_control is off)"
        return {
            "starting": "control process starting",
            "ready": "control process running",
            "restoring": "control process running; putting the study's controller back",
            "restarting": "control process died; restarting",
            "stopped": "control process stopped",
        }.get(self._state, self._state)

    def _poll_status(self) -> None:
        while not self._stop.wait(self.config.status_period_s):
            if self._state == "ready":
                self.poll_status()

    def poll_status(self) -> None:
        """Ask the running process for its status now (the poll thread's one step); a
        failure is recorded as :attr:`last_error`, shown as health."""
        # Read before the call: a reply can only come from this process (a dead one's
        # clients are closed before the next is started), so a poll that straddles a
        # restart is filed under the process that has gone.
        proc = self._proc
        try:
            status = self.call(Status())
        except Exception as exc:  # recorded, shown as health
            self.last_error = f"{STATUS_ERROR_PREFIX}{exc}"
            return
        self.last_status, self.last_status_at, self._status_of = status, time.time(), proc
        # A status error is about the last poll: the next answer ends it, so a green
        # badge never sits beside a stale "did not answer".
        if self.last_error is not None and self.last_error.startswith(STATUS_ERROR_PREFIX):
            self.last_error = None

    def status_silence_s(self) -> float | None:
        """How long a running control process has gone without answering ``status``,
        once that is longer than a few polls (None: it answers)."""
        if self._state != "ready":
            return None
        # A process that has not answered yet is silent since it became ready.
        since = self.last_status_at if self._current_status() is not None else self.ready_at
        if since is None:
            return None
        silent = time.time() - since
        return silent if silent > max(3.0, 5 * self.config.status_period_s) else None

    def health(self) -> RigHealth:
        """What the console shows: process state, restarts and the loop's own numbers."""
        status = self._ready_status()
        age = (
            None
            if status is None or self.last_status_at is None
            else time.time() - self.last_status_at
        )
        degraded = self.degraded()
        description = self.describe_state()
        if degraded:  # shown wherever the state is (both consoles' badges)
            description += "; degraded: " + "; ".join(degraded)
        # As plain values: health is served as JSON (rig_limits.py reads it back).
        return {
            "state": self._state if self._client_factory is not None else "offline",
            "description": description,
            "pid": self.pid,
            "restarts": self.restarts,
            "last_exit_code": self.last_exit_code,
            "last_error": self.last_error,
            "status_age_s": age,
            "status": None if status is None else status.to_wire(),
            "events": [{"t": t, "text": text} for t, text in self.events[-10:]],
            "degraded": degraded,
            #: The slow loop in words (also in ``degraded``): the badge says "slow loop".
            "slow_loop": self.slow_loop(),
        }

    def _current_status(self) -> ControlStatus | None:
        """The latest status if the process running now gave it (None: not yet)."""
        proc = self._proc
        return self.last_status if proc is not None and self._status_of is proc else None

    def _ready_status(self) -> ControlStatus | None:
        """The latest status of the running process while it is ready (None otherwise):
        until a restarted process first answers, the dead one's last status (recording,
        its controller) would describe a rig that no longer exists."""
        return self._current_status() if self._state == "ready" else None

    def slow_loop(self) -> str | None:
        """:func:`slow_loop_text` of the latest status while the process is ready."""
        return slow_loop_text(self._ready_status())

    def degraded(self) -> list[str]:
        """What works less than it should while the rig still runs (empty: nothing)."""
        problems = []
        silent_s = self.status_silence_s()
        if silent_s is not None:
            problems.append(f"the control process has not answered 'status' for {silent_s:.0f} s")
        slow = self.slow_loop()
        if slow is not None:
            problems.append(slow)
        status = self._ready_status()
        if status is not None and status.recording_aborted is not None:
            problems.append(f"the last recording failed: {status.recording_aborted}")
        if self.log_failure is not None:
            problems.append(
                f"{self.log_failure}; {self.log_write_failures} lines of the control "
                "process's output lost (the rig keeps running)"
            )
        return problems


def slow_loop_text(status: ControlStatus | None) -> str | None:
    """The loop's rate in words when, over its last second, it ticked more than
    :data:`~gelloforce.episode.info.RATE_TOLERANCE` below the rate it runs at (a busy
    machine): teleoperation lags and recordings get fewer rows than they ask for. None
    while it keeps its rate, or before it has run for a second."""
    from gelloforce.episode.info import RATE_TOLERANCE

    if status is None or status.tick < status.rate_hz or status.measured_rate_hz <= 0:
        return None
    if status.measured_rate_hz >= (1.0 - RATE_TOLERANCE) * status.rate_hz:
        return None
    return (
        f"the loop runs at {status.measured_rate_hz:.1f} Hz, below its "
        f"{status.rate_hz:g} Hz ({status.overruns} late ticks so far): the machine is too "
        "busy; recordings get fewer rows per second than they ask for"
    )


def _disk_problem(path: Path, exc: OSError) -> str:
    """``exc`` on ``path`` in words, with the free space where it is a disk's problem."""
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return f"cannot write {path}: {exc.strerror or exc}"
    return f"cannot write {path}: {exc.strerror or exc} ({free / 1e6:.1f} MB free there)"
