"""Carrying bytes between a Dynamixel host and a ``VirtualGello``: a pty, or an in-process port.

``PtyTransport`` makes the virtual GELLO a serial device: the unmodified SDK opens
``/dev/pts/N`` with ``PortHandler`` exactly as it opens a U2D2. pyserial configures a pty
like any tty; Linux accepts every standard termios speed on a pty (including B4000000),
so ``setBaudRate(57600)`` and ``setBaudRate(4000000)`` both work with no custom-baud
ioctl. The speed the host set is read back from the pty (``tcgetattr``) and only servos
configured to that Baud Rate answer, as on a real bus.

``InProcessPort`` duck-types ``dynamixel_sdk.PortHandler`` so the SDK's ``PacketHandler``,
``GroupSyncRead`` and ``GroupSyncWrite`` run against the emulator with no device, no
thread and no sleep: ``writePort`` hands the packet to the gello and queues its replies,
``readPort`` pops them. Its clock is virtual (the gello's simulated time), and a packet
"times out" as soon as the reply queue is empty: the emulator answers synchronously, so
an empty queue after a request means no more bytes will ever come. A silent servo
therefore costs no wall-clock time, and physics advances only by the caller's
``gello.step(dt)``, which keeps stepped simulations deterministic.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import threading
import time
import tty
from types import TracebackType

from gelloforce.control.clock import request_realtime_priority
from gelloforce.sim.dxl_protocol import Instruction, PacketParser
from gelloforce.sim.virtual_gello import VirtualGello
from gelloforce.sim.virtual_gello.protocol import READ_INSTRUCTIONS

#: Instructions answered from the registers alone (see ``PtyTransport``'s reply_first).
_ANSWERED_FROM_REGISTERS = READ_INSTRUCTIONS | {Instruction.PING}

#: Speeds ``dynamixel_sdk.PortHandler.getCFlagBaud`` accepts (others return False there too).
SDK_BAUD_RATES: frozenset[int] = frozenset(
    {
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        576000,
        921600,
        1000000,
        1152000,
        2000000,
        2500000,
        3000000,
        3500000,
        4000000,
    }
)
#: Same constant as ``dynamixel_sdk.port_handler.LATENCY_TIMER`` (ms).
_LATENCY_TIMER_MS = 16
_DEFAULT_BAUD = 1_000_000

#: termios speed constant -> bits per second, for reading back what the host configured.
_TERMIOS_SPEEDS: dict[int, int] = {
    getattr(termios, f"B{bps}"): bps for bps in SDK_BAUD_RATES if hasattr(termios, f"B{bps}")
}


class InProcessPort:
    """A ``PortHandler`` look-alike wired straight into a ``VirtualGello`` (see module doc).

    Args:
        gello: the emulator to talk to.
        port_name: reported by ``getPortName``; cosmetic.
        enforce_baud: only servos whose Baud Rate matches ``setBaudRate`` answer.
    """

    def __init__(
        self,
        gello: VirtualGello,
        port_name: str = "inprocess://virtual-gello",
        *,
        enforce_baud: bool = True,
    ) -> None:
        self.gello = gello
        self.port_name = port_name
        self.enforce_baud = enforce_baud
        self.is_open = False
        self.is_using = False
        self.baudrate = _DEFAULT_BAUD
        self.packet_start_time = 0.0
        self.packet_timeout = 0.0
        self.tx_time_per_byte = 0.0
        self._rx = bytearray()
        #: Total bytes the host has written; handy when debugging a driver.
        self.bytes_written = 0

    def openPort(self) -> bool:
        return self.setBaudRate(self.baudrate)

    def closePort(self) -> None:
        self.is_open = False
        self._rx.clear()

    def clearPort(self) -> None:
        self._rx.clear()

    def setPortName(self, port_name: str) -> None:
        self.port_name = port_name

    def getPortName(self) -> str:
        return self.port_name

    def setBaudRate(self, baudrate: int) -> bool:
        if baudrate not in SDK_BAUD_RATES:
            return False
        self.baudrate = baudrate
        self.tx_time_per_byte = (1000.0 / baudrate) * 10.0
        self.is_open = True
        self._rx.clear()
        return True

    def getBaudRate(self) -> int:
        return self.baudrate

    def getBytesAvailable(self) -> int:
        return len(self._rx)

    def readPort(self, length: int) -> bytes:
        if length <= 0 or not self._rx:
            return b""
        chunk = bytes(self._rx[:length])
        del self._rx[:length]
        return chunk

    def writePort(self, packet: bytes | list[int]) -> int:
        if not self.is_open:
            return 0
        data = bytes(packet)
        self.bytes_written += len(data)
        self._rx += self.gello.handle(data, self.baudrate if self.enforce_baud else None)
        return len(data)

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + _LATENCY_TIMER_MS * 2.0 + 2.0

    def setPacketTimeoutMillis(self, msec: float) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = msec

    def isPacketTimeout(self) -> bool:
        # Replies are queued synchronously by writePort: once the queue is drained nothing
        # else can arrive, which is exactly the condition the SDK waits out on a real line.
        if not self._rx:
            self.packet_timeout = 0
            return True
        return False

    def getCurrentTime(self) -> float:
        """Virtual milliseconds: the gello's simulated time."""
        return self.gello.time_s * 1000.0

    def getTimeSinceStart(self) -> float:
        return self.getCurrentTime() - self.packet_start_time

    def setupPort(self, cflag_baud: int) -> bool:
        return self.setBaudRate(cflag_baud)

    def getCFlagBaud(self, baudrate: int) -> int:
        return baudrate if baudrate in SDK_BAUD_RATES else -1


class PtyTransport:
    """Serve a ``VirtualGello`` on a pseudo-terminal from a responder thread.

    Args:
        gello: the emulator.
        realtime_physics: advance ``gello`` by the wall-clock time elapsed, before each
            request and from a background thread every ``physics_period_s`` (so the
            hand keeps moving the arm and the Bus Watchdog keeps time between requests).
            With False, physics moves only when someone calls ``gello.step``.
        physics_period_s: background physics period. The responder also steps on every
            request, so this only bounds how stale the arm can get between requests.
        reply_first: a read (the host waits for its reply) is answered from the
            registers as the last step left them and the physics step follows the reply,
            as a servo answers from its last control-loop refresh; a write still steps
            first, so a new goal never acts on time before it arrived. False steps
            before every request: the step's cost (0.1-0.5 ms) is then on the host's
            critical path, twice per tick of a 500 Hz loop that reads and writes.
        enforce_baud: only servos whose Baud Rate matches the pty's speed answer.
        idle_reset_s: a half-received packet older than this is discarded, as a servo's
            inter-byte timeout does, so one truncated packet cannot wedge the parser.
        realtime_priority: SCHED_FIFO priority of the responder thread and of the
            background physics thread, which shares its GIL (None: the scheduler's
            default). A servo answers within microseconds whatever the host
            runs; a responder at normal priority waits for a core whenever anything else
            is runnable, and the host's loop sees that wait as read latency.
    """

    def __init__(
        self,
        gello: VirtualGello,
        *,
        realtime_physics: bool = True,
        physics_period_s: float = 0.005,
        enforce_baud: bool = True,
        idle_reset_s: float = 0.05,
        reply_first: bool = True,
        realtime_priority: int | None = None,
    ) -> None:
        if physics_period_s <= 0 or idle_reset_s <= 0:
            raise ValueError("physics_period_s and idle_reset_s must be positive")
        self.gello = gello
        self.realtime_physics = realtime_physics
        self.physics_period_s = physics_period_s
        self.enforce_baud = enforce_baud
        self.idle_reset_s = idle_reset_s
        self.reply_first = reply_first
        self.realtime_priority = realtime_priority
        self._master: int | None = None
        self._slave: int | None = None
        self._wake_r: int | None = None
        self._wake_w: int | None = None
        self._device_path: str | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._last_step_t = 0.0
        self._parser = PacketParser()
        #: Instruction packets handled so far: a cheap health counter.
        self.packets_handled = 0
        #: Exception that ended the responder thread, if any.
        self.error: BaseException | None = None

    @property
    def device_path(self) -> str:
        """Slave side of the pty (e.g. ``/dev/pts/5``), what a host opens."""
        if self._device_path is None:
            raise RuntimeError("PtyTransport is not started")
        return self._device_path

    @property
    def running(self) -> bool:
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    def start(self) -> PtyTransport:
        if self._threads:
            raise RuntimeError("PtyTransport already started")
        self._master, self._slave = os.openpty()
        # Raw mode before any host opens it: no echo, no line discipline, 8-bit clean.
        tty.setraw(self._slave)
        # We keep the slave open ourselves, so a host closing its end never makes reads on
        # the master fail with EIO (the pty stays a stable device for reconnects).
        self._device_path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop.clear()
        self._last_step_t = time.perf_counter()
        self._threads = [
            threading.Thread(target=self._serve, name="virtual-gello-pty", daemon=True)
        ]
        if self.realtime_physics:
            self._threads.append(
                threading.Thread(
                    target=self._physics_loop, name="virtual-gello-physics", daemon=True
                )
            )
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        """Stop the threads and close the pty (idempotent)."""
        self._stop.set()
        if self._wake_w is not None:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
        for name in ("_master", "_slave", "_wake_r", "_wake_w"):
            fd = getattr(self, name)
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
                setattr(self, name, None)

    def __enter__(self) -> PtyTransport:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # ---------------------------------------------------------------- threads
    def _advance_physics(self) -> None:
        now = time.perf_counter()
        elapsed = now - self._last_step_t
        # Less than one physics step since the last one: keep the time for later rather
        # than paying a step's fixed cost per request (Present * at most 1 step stale,
        # about as often as a real servo refreshes them).
        if elapsed < self.gello.physics.config.dt_s:
            return
        self._last_step_t = now
        # Cap a catch-up (the process was suspended, a debugger paused it) at 0.1 s.
        self.gello.step(min(elapsed, 0.1))

    def _line_baud(self) -> int | None:
        if not self.enforce_baud or self._slave is None:
            return None
        try:
            speed = termios.tcgetattr(self._slave)[4]
        except termios.error:
            return None
        return _TERMIOS_SPEEDS.get(speed)

    def _serve(self) -> None:
        master, wake = self._master, self._wake_r
        assert master is not None and wake is not None
        if self.realtime_priority is not None:
            request_realtime_priority(self.realtime_priority)
        try:
            while not self._stop.is_set():
                readable, _, _ = select.select([master, wake], [], [], self.idle_reset_s)
                if not readable:
                    if self._parser.pending:
                        self._parser.reset()
                    continue
                if wake in readable:
                    return
                data = os.read(master, 4096)
                if not data:
                    continue
                with self.gello.lock:
                    packets = self._parser.feed(data)
                    step_after = self.reply_first and all(
                        p.instruction in _ANSWERED_FROM_REGISTERS for p in packets
                    )
                    if self.realtime_physics and not step_after:
                        self._advance_physics()
                    baud = self._line_baud()
                    replies = [self.gello.handle_packet(p, baud) for p in packets]
                    self.packets_handled += len(replies)
                reply = b"".join(replies)
                if reply:
                    os.write(master, reply)
                if self.realtime_physics and step_after:
                    with self.gello.lock:
                        self._advance_physics()
        except BaseException as exc:  # recorded for the owner to inspect
            self.error = exc

    def _physics_loop(self) -> None:
        # The same priority as the responder: the two share the GIL, and a responder under
        # SCHED_FIFO that waits for a GIL held by a preempted normal-class thread would
        # answer late after all (priority inversion; measured in benchmarks/loop_rate.py).
        if self.realtime_priority is not None:
            request_realtime_priority(self.realtime_priority)
        while not self._stop.wait(self.physics_period_s):
            with self.gello.lock:
                self._advance_physics()
