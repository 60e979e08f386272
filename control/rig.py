"""The rig, the central object: what the loop, the recorder and the apps ask of one.

A rig is a leader, a follower and what ties them together (the bus, the calibration,
the Jacobians of both arms, the cameras). Two implementations exist,
:class:`~control.hardware_rig.HardwareRig` (a GELLO on USB and a Franka) and
``sim.rig.SimRig`` (the virtual GELLO and the MuJoCo Panda); :class:`Rig` is the
surface they share, checked by the type checker wherever a rig is passed (the loop,
the control process, the recorder). Only what a simulation alone has (the operator's
hand, task reset) is in :class:`SimulatedRig`.

Why a Protocol and not a base class: the two rigs share no code, only a shape, and
the simulated one lives in a higher layer (``sim/``) that ``control/`` may not import.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from gelloforce.control.calibration import GelloCalibration
from gelloforce.control.follower.base import Follower
from gelloforce.control.leader import Leader

#: GELLO's Franka build is a scaled-down Panda: its link lengths relative to the
#: follower's, measured on the CAD of the Franka GELLO (about 0.6). The ``fp_jacobian``
#: law maps wrenches between the two arms with it.
GELLO_LENGTH_SCALE = 0.6


class Advanceable(Protocol):
    """Something simulated whose time the loop advances (virtual GELLO, MuJoCo)."""

    def advance(self, dt_s: float) -> None: ...


class BusHealth(Protocol):
    """The bus's counters as the status reports them (``BusStats`` and its process twin)."""

    def as_dict(self) -> dict[str, object]: ...


class LeaderBus(Protocol):
    """What the control process asks of the GELLO's bus: its counters, and to close it.

    A :class:`DynamixelBus`, or the :class:`~control.leader_process.ProcessLeader` that
    owns the bus in another process."""

    @property
    def stats(self) -> BusHealth: ...
    def close(self) -> None: ...


class Rig(Protocol):
    """What every rig offers (see the module docstring).

    The parts are read-only properties here so that a rig may hold a more specific kind
    (``GelloLeader`` for :class:`Leader`) without breaking the type checker.
    """

    @property
    def bus(self) -> LeaderBus: ...
    @property
    def leader(self) -> Leader: ...
    @property
    def follower(self) -> Follower: ...
    @property
    def calibration(self) -> GelloCalibration: ...
    @property
    def length_scale(self) -> float: ...
    @property
    def task(self) -> object:
        """A task object (``sim.tasks``) or None; the control process only passes it on."""
        ...

    @property
    def seed(self) -> int | None: ...

    @property
    def simulated(self) -> Sequence[Advanceable]:
        """What the loop advances by one period each tick (empty on real hardware)."""
        ...

    def follower_jacobian(self, q: np.ndarray) -> np.ndarray: ...
    def leader_jacobian(self, q: np.ndarray) -> np.ndarray: ...
    def render(self, camera: str, width: int, height: int) -> np.ndarray: ...

    # The recorder's frame source (control/frames.py): a snapshot in the tick, the
    # pixels on the writer thread.
    def frame_snapshot(self) -> object: ...
    def render_snapshot(
        self, snapshot: object, camera: str, width: int, height: int
    ) -> np.ndarray: ...
    def release_render_thread(self) -> None: ...
    def close(self) -> None: ...


@runtime_checkable
class SimulatedRig(Rig, Protocol):
    """A rig whose operator and task are simulated too (``sim.rig.SimRig``)."""

    def set_hand_target(self, q_rad: np.ndarray, gripper: float) -> None:
        """Where the simulated operator's hand pulls the virtual GELLO."""
        ...

    def hand_target(self) -> np.ndarray:
        """(7,) the hand's current joint target."""
        ...

    def scene_qpos(self) -> np.ndarray:
        """The whole MuJoCo ``qpos`` (arm and task objects), for the 3D viewer."""
        ...

    def task_success(self) -> bool | None:
        """Whether the simulated task is done now (None: no task)."""
        ...

    def reset(self, seed: int | None = None) -> int: ...
