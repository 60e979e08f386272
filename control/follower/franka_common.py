"""Pieces shared by the real Franka adapters: config, lazy import, target clipping, gripper.

Both panda-python and pylibfranka are optional (install extras); they are imported only
in ``connect`` so that the rest of gelloforce, and its tests, never need them.
"""

from __future__ import annotations

import importlib
import ipaddress
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol, TypedDict

import numpy as np

from gelloforce.control.follower.base import FollowerNotInstalledError
from gelloforce.control.follower.panda_constants import (
    DAMPING_NMS_RAD,
    DQ_MAX_RAD_S,
    STIFFNESS_NM_RAD,
    clip_to_joint_limits,
    validate_joint_vector,
)
from gelloforce.control.follower.target_speed import (
    CommandInterval,
    limit_speed,
    validate_speed_limits,
)

GRIPPER_MAX_WIDTH_M = 0.08
"""Franka Hand stroke (both fingers)."""


def import_optional(module: str, extra: str, package: str) -> ModuleType:
    """Import ``module`` or raise FollowerNotInstalledError naming the pip extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise FollowerNotInstalledError(
            f"the {package!r} package is not installed (needed to drive this robot); "
            f"install it with: pip install 'gelloforce[{extra}]'"
        ) from exc


class FrankaSettings(TypedDict, total=False):
    """:class:`FrankaConfig`'s fields but the robot's address, each optional: what
    ``build_hardware_rig`` takes beside the address (``follower_options``)."""

    stiffness_nm_rad: tuple[float, ...]
    damping_nms_rad: tuple[float, ...]
    max_speed_rad_s: tuple[float, ...] | None
    joint_limit_margin_rad: float
    use_gripper: bool
    gripper_speed_m_s: float
    gripper_force_n: float
    gripper_close_threshold: float
    gripper_hysteresis: float
    state_timeout_s: float | None


class FrankaOptions(FrankaSettings, total=False):
    """:class:`FrankaConfig`'s fields as keyword settings (``make_follower``), each optional."""

    hostname: str


@dataclass(frozen=True)
class FrankaConfig:
    """Settings shared by the Panda and FR3 adapters."""

    hostname: str = "172.16.0.2"
    """Robot (Control) address: IP or host name, as given to libfranka; Franka's manual
    uses 172.16.0.2 in its network set-up examples."""
    stiffness_nm_rad: tuple[float, ...] = tuple(STIFFNESS_NM_RAD)
    damping_nms_rad: tuple[float, ...] = tuple(DAMPING_NMS_RAD)
    max_speed_rad_s: tuple[float, ...] | None = None
    """Fastest the target may move per joint (rad/s; control/follower/target_speed.py).
    None: the robot's own joint velocity limits (the Panda's or the FR3's)."""
    joint_limit_margin_rad: float = 0.01
    use_gripper: bool = True
    gripper_speed_m_s: float = 0.1
    gripper_force_n: float = 20.0
    """Grasp force when the trigger closes (the Franka Hand allows up to 70 N)."""
    gripper_close_threshold: float = 0.5
    """Trigger fraction above which the hand grasps, below which it opens (with
    hysteresis ``gripper_hysteresis``): the Franka Hand takes seconds per motion, so it
    follows the trigger as open/closed rather than continuously."""
    gripper_hysteresis: float = 0.1
    state_timeout_s: float | None = None
    """FR3 only: how old the robot's state may get before the robot counts as gone (None:
    the adapter's default, 50 ms). Longer only for a simulated robot on a loaded machine
    (franka-sim is a Python 1 kHz server and stalls where a real FR3 never does)."""

    def __post_init__(self) -> None:
        if self.state_timeout_s is not None and not 0 < self.state_timeout_s <= 5:
            raise ValueError(f"state_timeout_s must be in (0, 5] s, got {self.state_timeout_s}")
        if not isinstance(self.hostname, str) or not self.hostname.strip():
            raise ValueError("hostname must be the robot's IP address or host name")
        if any(c.isspace() for c in self.hostname) or "/" in self.hostname:
            raise ValueError(f"hostname {self.hostname!r} is not an IP address or host name")
        try:
            ipaddress.ip_address(self.hostname)
        except ValueError:
            if not all(part.replace("-", "").isalnum() for part in self.hostname.split(".")):
                raise ValueError(
                    f"hostname {self.hostname!r} is not an IP address or host name"
                ) from None
        for name in ("stiffness_nm_rad", "damping_nms_rad"):
            arr = validate_joint_vector(name, getattr(self, name))
            if np.any(arr < 0):
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.max_speed_rad_s is not None:
            validate_speed_limits("max_speed_rad_s", self.max_speed_rad_s)
        for name in ("gripper_speed_m_s", "gripper_force_n"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        if self.gripper_force_n > 70.0:
            raise ValueError("gripper_force_n above 70 N exceeds the Franka Hand's rating")
        if not 0.0 <= self.joint_limit_margin_rad < 0.2:
            raise ValueError("joint_limit_margin_rad must be in [0, 0.2)")
        if not 0.0 < self.gripper_close_threshold < 1.0:
            raise ValueError("gripper_close_threshold must be in (0, 1)")
        low = self.gripper_close_threshold - self.gripper_hysteresis
        high = self.gripper_close_threshold + self.gripper_hysteresis
        if not (self.gripper_hysteresis >= 0.0 and low > 0.0 and high < 1.0):
            raise ValueError("gripper_hysteresis must keep threshold +- hysteresis inside (0, 1)")


class TargetClipper:
    """Joint-limit and speed clipping of targets, the simulated arm's rule
    (control/follower/target_speed.py) on the real adapters: the Panda's limits and
    velocity limits unless the config names its own speeds; the monotonic clock times
    the commands."""

    def __init__(
        self,
        config: FrankaConfig,
        q_start_rad: np.ndarray,
        default_speed_rad_s: np.ndarray = DQ_MAX_RAD_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._config = config
        self.max_speed_rad_s = np.asarray(
            default_speed_rad_s if config.max_speed_rad_s is None else config.max_speed_rad_s,
            dtype=float,
        )
        self._interval = CommandInterval(clock)
        self.q_target_rad = np.array(q_start_rad, dtype=float)

    def reset(self, q_rad: np.ndarray) -> None:
        """Start again from ``q_rad`` (a hold): the next command counts as the first."""
        self.q_target_rad = np.array(q_rad, dtype=float)
        self._interval.reset()

    def clip(self, q_target_rad: np.ndarray) -> np.ndarray:
        q = clip_to_joint_limits(
            validate_joint_vector("q_target_rad", q_target_rad),
            self._config.joint_limit_margin_rad,
        )
        return self.limit(q)

    def limit(self, q_rad: np.ndarray) -> np.ndarray:
        """Only the speed rule, on a target already inside the robot's range."""
        self.q_target_rad = limit_speed(
            self.q_target_rad, q_rad, self.max_speed_rad_s, self._interval.next()
        )
        return self.q_target_rad.copy()


class LibfrankaRobotState(Protocol):
    """What is read of libfranka's ``RobotState``, as pylibfranka and panda_py hand it
    over (untyped third-party)."""

    @property
    def q(self) -> Sequence[float]: ...
    @property
    def dq(self) -> Sequence[float]: ...
    @property
    def tau_ext_hat_filtered(self) -> Sequence[float]: ...


class GripperState(Protocol):
    """What is read of libfranka's ``GripperState`` (widths in m)."""

    @property
    def width(self) -> float: ...
    @property
    def max_width(self) -> float: ...


class FrankaGripper(Protocol):
    """What is called on libfranka's ``Gripper`` (panda-python's or pylibfranka's; untyped)."""

    def read_once(self) -> GripperState: ...
    def grasp(
        self, width: float, speed: float, force: float, epsilon_inner: float, epsilon_outer: float
    ) -> bool: ...
    def move(self, width: float, speed: float) -> bool: ...


class GripperWorker:
    """Runs the (blocking, seconds-long) Franka Hand motions off the control thread.

    ``request`` never blocks: it starts a grasp or an opening only when the trigger
    crosses the threshold and no motion is running; ``fraction_closed`` is the width
    measured after the last motion.
    """

    def __init__(self, gripper: FrankaGripper, config: FrankaConfig) -> None:
        self._gripper = gripper
        self._config = config
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="franka-gripper")
        self._busy: Future[None] | None = None
        self._closed = False
        self._lock = threading.Lock()
        state = gripper.read_once()
        self._max_width_m = float(state.max_width) or GRIPPER_MAX_WIDTH_M
        self._width_m = float(state.width)

    @property
    def fraction_closed(self) -> float:
        with self._lock:
            return float(np.clip(1.0 - self._width_m / self._max_width_m, 0.0, 1.0))

    def request(self, gripper: float) -> None:
        cfg = self._config
        want_closed = (
            gripper > cfg.gripper_close_threshold + cfg.gripper_hysteresis
            if not self._closed
            else gripper > cfg.gripper_close_threshold - cfg.gripper_hysteresis
        )
        if want_closed == self._closed or (self._busy is not None and not self._busy.done()):
            return
        self._closed = want_closed
        self._busy = self._executor.submit(self._move, want_closed)

    def _move(self, close: bool) -> None:
        cfg = self._config
        if close:
            # width 0 with a wide outer tolerance: "grasp whatever is between the fingers".
            self._gripper.grasp(0.0, cfg.gripper_speed_m_s, cfg.gripper_force_n, 0.08, 0.08)
        else:
            self._gripper.move(self._max_width_m, cfg.gripper_speed_m_s)
        width = float(self._gripper.read_once().width)
        with self._lock:
            self._width_m = width

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)
