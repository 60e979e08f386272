"""The GELLO's bus transactions on a thread of their own, overlapped with the loop's sleep.

Why: in a real-time loop that reads the leader, steps or commands the follower, then
writes the leader, the serial round trip sits on the tick's critical path. Its median is
small (0.4 ms over a pty at 4 Mbps) but its tail is not: the reply needs the servo (or
the virtual GELLO's process) and the kernel's tty worker to get a core, and on a
two-core machine with anything else runnable that wait is a scheduler time slice,
milliseconds. At 500 Hz that is a missed tick (``benchmarks/loop_rate.py``).

:class:`ThreadedLeader` keeps the :class:`~gelloforce.control.leader.Leader` protocol and
moves the bus work off the critical path, one tick ahead, as the GELLO software's own
driver reads its servos from a background thread:

* ``command_torque`` / ``zero_torque`` compute the goal currents in the caller's thread
  (so the loop records exactly what is sent) and hand them to the bus thread, which
  writes them at once and then reads the arm's next state, while the loop sleeps;
* ``read`` returns the state that read produced. It waits for it at most ``wait_s``
  (a cycle still running then means the bus is slow: the previous state is returned
  and counted in ``stale_reads``, the loop keeps its deadline);
* a bus failure in the thread (a servo that stops answering, a corrupt reply) is raised
  by the next ``read`` as the same :class:`DynamixelError`, so the loop's handling
  (fault after repeated failures, zero current to whoever still hears) is unchanged;
  any other failure there (the USB adapter pulled: an ``OSError``) ends the thread and
  every later ``read`` raises it as a bus error, as does a thread that completed no
  cycle for ``stale_after_s`` (as :class:`~gelloforce.control.leader_process.ProcessLeader`
  does): the loop never goes on with a state that has stopped changing.

The cost is age, not rate: the leader state a tick uses was read during the previous
tick's sleep, up to one period older than a synchronous read (2 ms at 500 Hz). The goal
current goes out as soon as it is computed, as before. Stepped (simulated) loops keep the
synchronous leader: their determinism is worth more than wall-clock time.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.dynamixel.errors import DynamixelError
from gelloforce.control.leader import GelloLeader, LeaderState
from gelloforce.control.leader_process import DEFAULT_STALE_AFTER_S

#: How long ``read`` waits for the bus thread's cycle to finish (s). The cycle was
#: started right after the previous tick's feedback, so normally it finished during the
#: loop's sleep and ``read`` does not wait at all.
DEFAULT_WAIT_S = 0.0005


class ThreadedLeader:
    """A :class:`GelloLeader` whose SYNC_WRITE + sync read run on a bus thread."""

    def __init__(
        self,
        leader: GelloLeader,
        wait_s: float = DEFAULT_WAIT_S,
        stale_after_s: float = DEFAULT_STALE_AFTER_S,
    ) -> None:
        if wait_s < 0 or stale_after_s <= 0:
            raise ValueError("wait_s must be >= 0 and stale_after_s > 0")
        self.leader = leader
        self.dof = leader.dof
        self.wait_s = wait_s
        self.stale_after_s = stale_after_s
        #: Ticks whose ``read`` returned the previous state (the bus thread was not done).
        self.stale_reads = 0
        self._cond = threading.Condition()
        self._pending: np.ndarray | None = None  # Goal Current values to write next
        self._requested = 0  # cycles asked for
        self._completed = 0  # cycles finished (successfully or not)
        self._latest: LeaderState | None = None
        #: Since when the bus thread owes a cycle (monotonic): the first command it has
        #: not finished was posted then.
        self._owed_since = 0.0
        self._error: DynamixelError | None = None
        self._died: DynamixelError | None = None  # the bus thread ended on this
        self._stop = False
        self._thread: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------
    def connect(self) -> None:
        """Connect the GELLO (unless it is), take a first reading, start the bus thread."""
        if not self.leader.connected:
            self.leader.connect()
        self._latest = self.leader.read()
        self._died = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="gello-bus", daemon=True)
        self._thread.start()

    def disconnect(self) -> None:
        """Stop the bus thread (after its current cycle), then zero and release the GELLO."""
        thread = self._thread
        if thread is not None:
            with self._cond:
                self._stop = True
                self._cond.notify_all()
            thread.join(timeout=5.0)
            self._thread = None
        self.leader.disconnect()

    # -- the Leader protocol ---------------------------------------------------------------
    def read(self) -> LeaderState:
        """The state the bus thread read after the last command (waits <= ``wait_s``)."""
        with self._cond:
            if self._thread is None or self._latest is None:
                raise DynamixelError(None, "read", "the leader is not connected")
            if self._completed < self._requested:
                self._cond.wait_for(lambda: self._completed >= self._requested, self.wait_s)
            if self._error is not None:
                error, self._error = self._error, None
                raise error
            if self._died is not None:
                raise self._died
            if self._completed < self._requested:
                age_s = time.monotonic() - self._owed_since
                if age_s > self.stale_after_s:
                    raise DynamixelError(
                        None,
                        "read",
                        f"the GELLO's bus thread completed no cycle for {age_s * 1e3:.0f} ms "
                        f"(limit {self.stale_after_s * 1e3:.0f} ms)",
                    )
                self.stale_reads += 1
            return self._latest

    def command_torque(self, tau_nm: np.ndarray) -> np.ndarray:
        """Hand the goal currents for ``tau_nm`` to the bus thread; returns them (mA)."""
        raw = self.leader.goal_current_raw(tau_nm)
        self._post(raw)
        return self.leader.goal_current_ma(raw)

    def zero_torque(self) -> None:
        self._post(np.zeros(len(self.leader.ids), dtype=int))

    def max_torque_nm(self) -> np.ndarray:
        return self.leader.max_torque_nm()

    @property
    def calibration(self) -> GelloCalibration:
        """The wrapped GELLO's calibration: leader compensation takes its identified
        masses (``[dynamics]``) from here, threaded bus or not."""
        return self.leader.calibration

    # -- the bus thread --------------------------------------------------------------------
    def _post(self, raw: np.ndarray) -> None:
        with self._cond:
            # The newest command replaces one not yet written: what counts is the latest.
            self._pending = raw
            if self._completed >= self._requested:
                self._owed_since = time.monotonic()
            self._requested += 1
            self._cond.notify_all()

    def _run(self) -> None:
        started = 0

        def work_or_stop() -> bool:
            return self._stop or self._requested > started

        while True:
            with self._cond:
                self._cond.wait_for(work_or_stop)
                if self._stop:
                    return
                raw, self._pending = self._pending, None
                started = self._requested
            state: LeaderState | None = None
            error: DynamixelError | None = None
            try:
                if raw is not None:
                    self.leader.write_goal_current_raw(raw)
                state = self.leader.read()
            except DynamixelError as exc:
                error = exc
            except Exception as exc:  # the thread cannot go on: every read says why
                with self._cond:
                    self._died = DynamixelError(
                        None, "read", f"the GELLO's bus thread stopped: {exc!r}"
                    )
                    self._completed = started
                    self._cond.notify_all()
                return
            with self._cond:
                if state is not None:
                    self._latest = state
                if error is not None:
                    self._error = error
                self._completed = started
                self._cond.notify_all()
