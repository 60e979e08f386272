"""The paper's two real-robot tasks, Drawer Opening and Whiteboard Erasing, scored by hand.

Both are also simulated (:mod:`gelloforce.sim.tasks.drawer_opening`,
:mod:`gelloforce.sim.tasks.whiteboard_erasing`), and the registry's ``drawer_opening`` and
``whiteboard_erasing`` are the simulated ones; each pair carries one name so episodes
from the robot and from MuJoCo are one task. On the robot the task is a label (the
evaluation asks the experimenter for each rollout's result); :class:`RealDrawerOpening`
and :class:`RealWhiteboardErasing` hold the hand-scoring rules for it.
"""

from __future__ import annotations

from typing import ClassVar

from gelloforce.sim.tasks.base import ManualField, RealTask


class RealDrawerOpening(RealTask):
    """Pull a drawer open; the experimenter measures how far it moved with a ruler."""

    name: ClassVar[str] = "drawer_opening"
    description: ClassVar[str] = "Grasp the drawer's handle and pull the drawer open."
    success_threshold_cm: ClassVar[float] = 15.0
    success_criterion: ClassVar[str] = (
        "Success when the drawer is opened by at least 15 cm (measure at the drawer front)."
    )
    manual_fields: ClassVar[tuple[ManualField, ...]] = (
        ManualField(
            key="opening_cm",
            label="Drawer opening, measured at the front",
            unit="cm",
            min_value=0.0,
            max_value=100.0,
        ),
    )

    def _is_success(self, values: dict[str, float]) -> bool:
        return values["opening_cm"] >= self.success_threshold_cm


class RealWhiteboardErasing(RealTask):
    """Wipe a marker drawing off a whiteboard; the experimenter estimates what is gone."""

    name: ClassVar[str] = "whiteboard_erasing"
    description: ClassVar[str] = (
        "Pick up the eraser and wipe the marker drawing off the whiteboard."
    )
    success_threshold_fraction: ClassVar[float] = 0.5
    success_criterion: ClassVar[str] = (
        "Success when most of the mark is erased: more than half of its area is gone."
    )
    manual_fields: ClassVar[tuple[ManualField, ...]] = (
        ManualField(
            key="fraction_erased",
            label="Fraction of the mark erased (0 = untouched, 1 = all gone)",
            unit="fraction",
            min_value=0.0,
            max_value=1.0,
        ),
    )

    def _is_success(self, values: dict[str, float]) -> bool:
        return values["fraction_erased"] > self.success_threshold_fraction
