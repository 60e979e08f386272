"""Scripted demonstrators: one expert per simulated task, acting only through GELLO's hand."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from gelloforce.sim.experts.base import (
    Expert,
    ExpertAction,
    ExpertConfig,
    ExpertLog,
    ScriptedExpert,
)
from gelloforce.sim.experts.door_opening import DoorOpeningExpert
from gelloforce.sim.experts.drawer_opening import DrawerOpeningExpert
from gelloforce.sim.experts.nut_assembly import NutAssemblyExpert
from gelloforce.sim.experts.whiteboard_erasing import WhiteboardErasingExpert

EXPERTS: dict[str, Callable[..., ScriptedExpert]] = {
    NutAssemblyExpert.task_name: NutAssemblyExpert,
    DoorOpeningExpert.task_name: DoorOpeningExpert,
    DrawerOpeningExpert.task_name: DrawerOpeningExpert,
    WhiteboardErasingExpert.task_name: WhiteboardErasingExpert,
}
"""Expert factories by task name (the names of ``sim.tasks.TASKS``' simulated tasks)."""


class UnknownExpertError(KeyError):
    """No scripted expert for a task name; the message lists those that exist."""

    def __str__(self) -> str:
        return str(self.args[0])


def make_expert(
    task_name: str,
    seed: int | None = None,
    *,
    vary: bool = False,
    miss_probability: float | None = None,
) -> ScriptedExpert:
    """A fresh expert for ``task_name``; call ``reset(rig, seed)`` before each episode.

    ``seed`` is the default for a ``reset(rig)`` without one (else the rig's seed is used).
    ``vary`` gives the operator-like variation (:meth:`ExpertConfig.human_like`: random
    speed, offsets, pauses, some missed first grasps) instead of the deterministic default.
    ``miss_probability`` (None: the config's own, 0 or 0.15 with ``vary``) plants missed
    first grasps without the rest of the variation: the recoveries whose only cue is the
    missing resistance, in otherwise deterministic demonstrations.
    """
    try:
        factory = EXPERTS[task_name]
    except (KeyError, TypeError):
        names = ", ".join(sorted(EXPERTS))
        raise UnknownExpertError(
            f"no scripted expert for task {task_name!r}; experts exist for: {names}"
        ) from None
    defaults = factory().config  # the task's own limits (e.g. its time-out)
    config = ExpertConfig.human_like(max_duration_s=defaults.max_duration_s) if vary else defaults
    if miss_probability is not None:
        config = dataclasses.replace(config, miss_probability=miss_probability)
    expert = factory(config)
    expert.default_seed = seed
    return expert


__all__ = [
    "EXPERTS",
    "DoorOpeningExpert",
    "DrawerOpeningExpert",
    "Expert",
    "ExpertAction",
    "ExpertConfig",
    "ExpertLog",
    "NutAssemblyExpert",
    "ScriptedExpert",
    "UnknownExpertError",
    "WhiteboardErasingExpert",
    "make_expert",
]
