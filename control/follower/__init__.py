"""Follower arms behind one interface; the real ones (Panda, FR3) are built here.

``make_follower("panda", **config)`` looks the kind up in ``FOLLOWERS``; each entry turns
keyword settings into its config dataclass (validated there) and builds the follower.
Nothing heavy is imported until a follower is connected (panda-python / pylibfranka).

The simulated Panda (``gelloforce.sim.sim_follower.SimPandaFollower``) implements the
same protocol but is not in this registry: ``control`` sits below ``sim`` and never
imports it; the code that assembles a simulated rig (``gelloforce.sim.rig``) builds it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Unpack

from gelloforce.control.follower.base import (
    Follower,
    FollowerError,
    FollowerNotInstalledError,
    FollowerState,
    FollowerUnreachableError,
    SimulatedFollower,
)

if TYPE_CHECKING:
    from gelloforce.control.follower.franka_common import FrankaOptions

FollowerFactory = Callable[..., Follower]


def _make_panda(**config: Unpack[FrankaOptions]) -> Follower:
    from gelloforce.control.follower.franka_common import FrankaConfig
    from gelloforce.control.follower.panda_py_follower import PandaPyFollower

    return PandaPyFollower(FrankaConfig(**config))


def _make_fr3(**config: Unpack[FrankaOptions]) -> Follower:
    from gelloforce.control.follower.franka_common import FrankaConfig
    from gelloforce.control.follower.pylibfranka_follower import PylibfrankaFollower

    return PylibfrankaFollower(FrankaConfig(**config))


#: The kind a command builds when none is named (the paper's robot).
DEFAULT_FOLLOWER = "panda"

FOLLOWERS: dict[str, FollowerFactory] = {
    "panda": _make_panda,
    "fr3": _make_fr3,
}


def make_follower(kind: str, **config: Unpack[FrankaOptions]) -> Follower:
    """Build (not connect) a follower of ``kind`` with keyword settings of its config.

    Raises:
        ValueError: unknown kind, or a setting out of range.
        TypeError: a setting the kind's config does not have.
    """
    try:
        factory = FOLLOWERS[kind]
    except KeyError:
        raise ValueError(
            f"unknown follower {kind!r}; choose one of: {', '.join(sorted(FOLLOWERS))}"
        ) from None
    return factory(**config)


__all__ = [
    "DEFAULT_FOLLOWER",
    "FOLLOWERS",
    "Follower",
    "FollowerError",
    "FollowerNotInstalledError",
    "FollowerState",
    "FollowerUnreachableError",
    "SimulatedFollower",
    "make_follower",
]
