"""`gelloforce doctor`: what is on the bus, and what to change for fast operation.

GELLO works at GELLO's defaults (57600 baud, Return Delay 250 × 2 µs, a 16 ms USB
latency timer), but one tick then costs ~35 ms on the wire and the loop cannot go past
~25 Hz. At 4 Mbps with Return Delay 0 and a 1 ms latency timer the same read + write
takes about 0.5 ms. The doctor reads every servo, says which of these are off, and how
to fix each.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.constants import (
    BAUD_RATE_BPS,
    BAUD_RATE_VALUE,
    GELLO_BAUD_BPS,
    OperatingMode,
)
from gelloforce.control.dynamixel.control_table import Reg
from gelloforce.control.dynamixel.errors import DynamixelError, decode_hardware_error
from gelloforce.control.realtime_setup import cpu_latency_writable, fifo_allowed, host_advice

RECOMMENDED_BAUD = GELLO_BAUD_BPS
OPERATING_MODE_NAMES = {int(mode): mode.label for mode in OperatingMode}


@dataclass
class ServoReport:
    servo_id: int
    model_number: int
    model_name: str
    firmware: int
    baud_rate_bps: int
    return_delay_us: int
    operating_mode: str
    current_limit_raw: int
    hardware_errors: list[str]


@dataclass
class DoctorReport:
    device: str
    servos: list[ServoReport] = field(default_factory=list)
    missing_ids: list[int] = field(default_factory=list)
    latency_timer_ms: int | None = None
    #: The host's real-time set-up (``control/realtime_setup.py``): SCHED_FIFO allowed,
    #: the CPU wake-up latency request possible.
    realtime_fifo: bool = False
    cpu_latency_request: bool = False
    advice: list[str] = field(default_factory=list)

    def render(self) -> str:
        lines = [f"Dynamixel bus on {self.device}"]
        for s in self.servos:
            errors = ", ".join(s.hardware_errors) or "none"
            lines.append(
                f"  ID {s.servo_id:3d}  {s.model_name:<12} (model {s.model_number}, fw {s.firmware})  "
                f"{s.baud_rate_bps} bps  return delay {s.return_delay_us} us  mode {s.operating_mode}  "
                f"current limit {s.current_limit_raw}  hardware errors: {errors}"
            )
        if self.missing_ids:
            lines.append(f"  no answer from ID(s) {self.missing_ids}")
        if self.latency_timer_ms is None:
            lines.append("  USB latency timer: not exposed by the OS for this device")
        else:
            lines.append(f"  USB latency timer: {self.latency_timer_ms} ms")
        lines.append(
            "Host: SCHED_FIFO "
            + ("allowed" if self.realtime_fifo else "not allowed")
            + ", CPU wake-up latency request "
            + ("possible" if self.cpu_latency_request else "not possible")
        )
        lines.append(
            "Advice:" if self.advice else "Advice: none, the bus is set up for fast operation."
        )
        lines += [f"  - {a}" for a in self.advice]
        return "\n".join(lines)


def usb_latency_timer_ms(device: str) -> int | None:
    """FTDI adapters expose their latency timer in sysfs; others (and ptys) do not."""
    name = Path(os.path.realpath(device)).name
    path = Path("/sys/bus/usb-serial/devices") / name / "latency_timer"
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def diagnose(bus: DynamixelBus, device: str, ids: range | list[int] = range(1, 9)) -> DoctorReport:
    report = DoctorReport(device=device)
    for servo_id in ids:
        try:
            model = bus.ping(servo_id)
        except DynamixelError:
            report.missing_ids.append(servo_id)
            continue
        try:
            hw = bus.read(servo_id, Reg.HARDWARE_ERROR_STATUS)
        except DynamixelError as exc:
            hw = getattr(exc, "hardware_status", 0)
        baud_value = bus.read(servo_id, Reg.BAUD_RATE)
        report.servos.append(
            ServoReport(
                servo_id=servo_id,
                model_number=model,
                model_name=bus.table(servo_id).model_name.upper().replace("_", "-"),
                firmware=bus.read(servo_id, Reg.FIRMWARE_VERSION),
                baud_rate_bps=BAUD_RATE_BPS.get(baud_value, -1),
                return_delay_us=2 * bus.read(servo_id, Reg.RETURN_DELAY_TIME),
                operating_mode=OPERATING_MODE_NAMES.get(
                    bus.read(servo_id, Reg.OPERATING_MODE), "unknown"
                ),
                current_limit_raw=bus.read(servo_id, Reg.CURRENT_LIMIT),
                hardware_errors=decode_hardware_error(hw),
            )
        )
    report.latency_timer_ms = usb_latency_timer_ms(device)
    report.realtime_fifo = fifo_allowed()
    report.cpu_latency_request = cpu_latency_writable()
    report.advice = advise(report) + host_advice()
    return report


def advise(report: DoctorReport) -> list[str]:
    advice = []
    slow = [s.servo_id for s in report.servos if s.baud_rate_bps != RECOMMENDED_BAUD]
    if slow:
        advice.append(
            f"set Baud Rate to {RECOMMENDED_BAUD / 1e6:g} Mbps (register value "
            f"{BAUD_RATE_VALUE[RECOMMENDED_BAUD]}) on ID(s) {slow} with Dynamixel Wizard, "
            f"then open the bus at {RECOMMENDED_BAUD}"
        )
    delayed = [s.servo_id for s in report.servos if s.return_delay_us > 0]
    if delayed:
        advice.append(
            f"set Return Delay Time to 0 on ID(s) {delayed} (saves up to 0.5 ms per servo)"
        )
    if report.latency_timer_ms is not None and report.latency_timer_ms > 1:
        name = Path(os.path.realpath(report.device)).name
        advice.append(
            f"set the USB latency timer to 1 ms: echo 1 | sudo tee /sys/bus/usb-serial/devices/{name}/latency_timer "
            "(or a udev rule, so it survives replugging)"
        )
    faulty = [s.servo_id for s in report.servos if s.hardware_errors]
    if faulty:
        advice.append(
            f"servo(s) {faulty} report hardware errors: check supply voltage and load, then reboot them"
        )
    if report.missing_ids:
        advice.append(
            f"ID(s) {report.missing_ids} did not answer: check cabling, power, IDs and baud rate"
        )
    return advice
