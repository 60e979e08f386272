"""The real rig: a GELLO on a USB adapter and a Franka through panda-python or pylibfranka."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.dynamixel.bus import DynamixelBus
from gelloforce.control.dynamixel.constants import GELLO_BAUD_BPS
from gelloforce.control.follower.base import Follower
from gelloforce.control.leader import GelloLeader, LeaderConfig
from gelloforce.control.leader_process import ProcessLeader
from gelloforce.control.rig import GELLO_LENGTH_SCALE
from gelloforce.control.threaded_leader import ThreadedLeader

if TYPE_CHECKING:
    from gelloforce.control.cameras import CameraSet
    from gelloforce.control.dynamics import PandaDynamics
    from gelloforce.control.follower.franka_common import FrankaSettings
    from gelloforce.control.rig import Advanceable

#: Where the GELLO's bus can run (``build_hardware_rig``'s ``leader_bus``).
LEADER_BUS_KINDS = ("tick", "thread", "process")


@dataclass
class HardwareRig:
    """Same surface as :class:`sim.rig.SimRig`, minus what only a simulation has."""

    bus: DynamixelBus | ProcessLeader
    #: The GELLO; with its bus on a thread (``control/threaded_leader.py``) or in a process
    #: of its own (``control/leader_process.py``, which is then ``bus`` too).
    leader: GelloLeader | ThreadedLeader | ProcessLeader
    follower: Follower
    calibration: GelloCalibration
    dynamics: PandaDynamics
    length_scale: float = GELLO_LENGTH_SCALE
    task: object = None
    seed: int | None = None
    #: :class:`control.cameras.CameraSet` of the rig's real cameras, if any were given.
    cameras: CameraSet | None = None

    @property
    def simulated(self) -> list[Advanceable]:
        return []

    def follower_jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.dynamics.jacobian(q)

    def leader_jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.dynamics.jacobian(q, length_scale=self.length_scale)

    def render(self, camera: str, width: int, height: int) -> np.ndarray:
        """The camera's newest frame at ``height`` x ``width`` (never waits for a new one)."""
        if self.cameras is None:
            from gelloforce.control.cameras import CameraError

            raise CameraError(f"no cameras on this rig; give --camera-source {camera}=/dev/videoN")
        return self.cameras.render(camera, width, height)

    def frame_snapshot(self) -> object:
        """Each camera's newest frame as it is now (references, no copy or resize)."""
        if self.cameras is None:
            from gelloforce.control.cameras import CameraError

            raise CameraError("no cameras on this rig; give --camera-source NAME=/dev/videoN")
        return self.cameras.frame_snapshot()

    def render_snapshot(self, snapshot: object, camera: str, width: int, height: int) -> np.ndarray:
        from gelloforce.control.cameras import CameraError

        if self.cameras is None:
            raise CameraError("no cameras on this rig")
        return self.cameras.render_snapshot(snapshot, camera, width, height)

    def release_render_thread(self) -> None:
        """Resizing keeps nothing per thread."""

    def close(self) -> None:
        try:
            self.leader.disconnect()
        finally:
            try:
                self.follower.disconnect()
                self.bus.close()
            finally:
                if self.cameras is not None:
                    self.cameras.close()


def build_hardware_rig(
    leader_port: str,
    calibration_path: str | Path,
    follower_kind: str,
    robot_address: str,
    baud_rate: int = GELLO_BAUD_BPS,
    camera_sources: Mapping[str, str] | None = None,
    follower_options: FrankaSettings | None = None,
    leader_bus: str = "tick",
    bus_priority: int | None = None,
) -> HardwareRig:
    """Open the cameras and the GELLO, connect the robot; every failure names the device.

    Cameras open first: a missing camera is found before anything moves.
    ``leader_bus`` says where the GELLO's bus transactions run: ``tick`` (the loop's
    thread), ``thread`` (:class:`~gelloforce.control.threaded_leader.ThreadedLeader`) or
    ``process`` (:class:`~gelloforce.control.leader_process.ProcessLeader`, SCHED_FIFO
    ``bus_priority`` if given), for rates where the serial round trip's tail would miss
    ticks.
    """
    if leader_bus not in LEADER_BUS_KINDS:
        raise ValueError(f"leader_bus must be one of {LEADER_BUS_KINDS}, got {leader_bus!r}")
    from gelloforce.control.cameras import CameraSet
    from gelloforce.control.dynamics import PandaDynamics
    from gelloforce.control.follower import make_follower

    calibration = GelloCalibration.load(calibration_path)
    cameras = CameraSet(camera_sources) if camera_sources else None
    try:
        bus: DynamixelBus | ProcessLeader
        leader: GelloLeader | ThreadedLeader | ProcessLeader
        if leader_bus == "process":
            leader = bus = ProcessLeader(
                leader_port,
                calibration,
                LeaderConfig(),
                baud_rate=baud_rate,
                realtime_priority=bus_priority,
            )
        else:
            bus = DynamixelBus.open(leader_port, baud_rate=baud_rate)
            gello = GelloLeader(bus, calibration, LeaderConfig())
            leader = ThreadedLeader(gello) if leader_bus == "thread" else gello
        leader.connect()
        try:
            follower = make_follower(
                follower_kind, hostname=robot_address, **(follower_options or {})
            )
            follower.connect()
        except Exception:
            leader.disconnect()
            bus.close()
            raise
    except Exception:
        if cameras is not None:
            cameras.close()
        raise
    return HardwareRig(
        bus=bus,
        leader=leader,
        follower=follower,
        calibration=calibration,
        dynamics=PandaDynamics(),
        cameras=cameras,
    )
