"""Task interfaces: simulated tasks that live in a MuJoCo scene, real tasks scored by hand."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np


class Task(ABC):
    """What every task shares, simulated or real.

    Episodes store ``name`` in their metadata; the recorder and the study console look a
    task up by that name in ``sim.tasks.TASKS``, so the name is the task's identity.
    """

    name: ClassVar[str]
    simulated: ClassVar[bool]
    description: ClassVar[str]
    success_criterion: ClassVar[str]
    """One sentence shown to whoever judges the episode (a person or the success check)."""


class TaskNotBoundError(RuntimeError):
    """Raised when a simulated task is used before ``build`` and ``bind``."""


class SimTask(Task):
    """A task that adds its objects to a MuJoCo scene and checks its own success.

    Life cycle: ``build(spec, table_top_z)`` once while the scene is assembled, then the
    scene is compiled, then ``bind(model, data)`` once, then ``reset(model, data, seed)``
    per episode. Reset only writes ``data`` (joint positions, velocities, mocap poses), so
    a new episode never recompiles the model: the control process keeps one model for its
    whole life and the viewer keeps showing the same geometry.

    Every element a task adds is named ``<task name>/<part>`` so tasks never clash with
    the robot's or the scene's names.
    """

    simulated: ClassVar[bool] = True

    def __init__(self) -> None:
        self._table_top_z: float | None = None
        self._bound_model: mujoco.MjModel | None = None

    # --- life cycle -------------------------------------------------------------------

    @abstractmethod
    def build(self, spec: mujoco.MjSpec, table_top_z: float) -> None:
        """Add the task's bodies, joints, geoms and sites to ``spec``.

        Args:
            spec: the scene being assembled; the table top is the plane z = table_top_z.
            table_top_z: height of the table's top surface in the world frame (m).
        """

    @abstractmethod
    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Look up the ids of the task's elements in the compiled model."""

    @abstractmethod
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, seed: int) -> None:
        """Put the task's objects in the pose drawn from ``seed``, at rest, in place.

        Touches only the task's own state (its joints and mocap bodies) and ends with
        ``mj_forward`` so ``targets`` and ``success`` are valid at once. The caller resets
        the rest of the scene (usually ``mj_resetData`` and the robot's home pose) before.
        """

    # --- queries ----------------------------------------------------------------------

    @abstractmethod
    def success(
        self, model: mujoco.MjModel, data: mujoco.MjData, gripper_open: bool | None = None
    ) -> bool:
        """Whether the task is solved in the current state (after ``mj_forward``/``mj_step``).

        Args:
            gripper_open: the gripper's commanded state where the caller knows it; tasks
                that require a release use it, others ignore it (see each task).
        """

    @abstractmethod
    def metrics(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        """A few numbers describing progress, recorded with the episode (units in keys)."""

    @abstractmethod
    def targets(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """World-frame poses and states a scripted expert plans with (units in keys)."""

    #: Whether :meth:`after_physics_step` must run after every physics step. Most tasks'
    #: state is MuJoCo's own (joints, contacts), integrated by ``mj_step``; a task with
    #: state MuJoCo does not integrate (ink that a wipe removes) sets this, and whoever
    #: steps the physics calls the hook (``SimPandaFollower.step_hooks``, registered by
    #: ``build_sim_rig``; a test stepping ``mj_step`` itself calls it after each step).
    steps_with_physics: ClassVar[bool] = False

    def after_physics_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Update the task's own state from the step ``mj_step`` has just taken.

        Runs at the physics rate (1 kHz), so it must be cheap. Does nothing by default.
        """
        del model, data

    #: Names of the entries of :meth:`env_state`, in order (units in names).
    env_state_names: ClassVar[tuple[str, ...]] = ()

    def env_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """The task objects' state as a flat vector (``env_state_names``), recorded with
        simulated episodes so a diagnostic policy can read it in place of images: if a
        policy that *knows* where the objects are cannot do the task, the problem is the
        data or the controller, not vision."""
        raise NotImplementedError(f"{type(self).__name__} has no env_state")

    # --- helpers for subclasses -------------------------------------------------------

    def _remember_table(self, table_top_z: float) -> None:
        if not math.isfinite(table_top_z):
            raise ValueError(f"table_top_z must be a finite height in m, got {table_top_z!r}")
        self._table_top_z = float(table_top_z)

    @property
    def table_top_z(self) -> float:
        """Height of the table top (m) given to ``build``."""
        if self._table_top_z is None:
            raise TaskNotBoundError(f"task {self.name!r}: call build(spec, table_top_z) first")
        return self._table_top_z

    def _part(self, part: str) -> str:
        """The scene name of one of this task's parts."""
        return f"{self.name}/{part}"

    def _id(self, model: mujoco.MjModel, obj: mujoco.mjtObj, part: str) -> int:
        """Id of a named part, with an error that says what went wrong."""
        name = self._part(part)
        idx = mujoco.mj_name2id(model, obj, name)
        if idx < 0:
            raise TaskNotBoundError(
                f"task {self.name!r}: no {obj.name.removeprefix('mjOBJ_').lower()} named "
                f"{name!r} in the model; was build() called on the spec this model came from?"
            )
        return idx

    def _check_model(self, model: mujoco.MjModel) -> None:
        """Refuse a model the task was not bound to (ids would silently point elsewhere)."""
        if self._bound_model is None:
            raise TaskNotBoundError(f"task {self.name!r}: call bind(model, data) first")
        if model is not self._bound_model:
            raise TaskNotBoundError(
                f"task {self.name!r}: bound to another model; call bind() with this one"
            )


def check_seed(seed: int) -> int:
    """Validate an episode seed (a non-negative int, as numpy's generators need)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


@dataclass(frozen=True)
class ManualField:
    """One value the experimenter enters by hand after a real episode."""

    key: str
    """Key in the ``manual`` dict passed to ``RealTask.score`` (units in the name)."""
    label: str
    """What the console shows next to the input."""
    unit: str
    min_value: float
    max_value: float

    def __post_init__(self) -> None:
        if not self.key.isidentifier():
            raise ValueError(f"manual field key must be an identifier, got {self.key!r}")
        if not (math.isfinite(self.min_value) and math.isfinite(self.max_value)):
            raise ValueError(f"field {self.key!r}: bounds must be finite")
        if self.min_value >= self.max_value:
            raise ValueError(
                f"field {self.key!r}: min_value {self.min_value} must be below "
                f"max_value {self.max_value}"
            )

    def parse(self, raw: object) -> float:
        """The entered value as a float, or a ValueError saying what is wrong with it."""
        if isinstance(raw, bool):
            raise ValueError(f"{self.key}: expected a number in {self.unit}, got {raw!r}")
        try:
            value = float(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(f"{self.key}: expected a number in {self.unit}, got {raw!r}") from None
        if not math.isfinite(value) or not self.min_value <= value <= self.max_value:
            raise ValueError(
                f"{self.key}: {raw!r} is outside {self.min_value}..{self.max_value} {self.unit}"
            )
        return value


class RealTask(Task):
    """A task performed on the real robot; the experimenter measures and enters the result.

    Real sessions go through the same recorder as simulated ones: the episode's success
    label comes from ``score(manual)`` instead of a physics check, so datasets from both
    worlds are labelled the same way.
    """

    simulated: ClassVar[bool] = False
    manual_fields: ClassVar[tuple[ManualField, ...]]

    def parse_manual(self, manual: Mapping[str, object]) -> dict[str, float]:
        """Validate the experimenter's entries: every field present, numeric, in range."""
        known = {f.key for f in self.manual_fields}
        unknown = sorted(set(manual) - known)
        if unknown:
            raise ValueError(
                f"task {self.name!r}: unknown manual field(s) {unknown}; expected {sorted(known)}"
            )
        missing = [f.key for f in self.manual_fields if f.key not in manual]
        if missing:
            raise ValueError(f"task {self.name!r}: missing manual field(s) {missing}")
        return {f.key: f.parse(manual[f.key]) for f in self.manual_fields}

    def score(self, manual: Mapping[str, object]) -> bool:
        """Success label of a real episode from the experimenter's entries."""
        return self._is_success(self.parse_manual(manual))

    @abstractmethod
    def _is_success(self, values: dict[str, float]) -> bool:
        """The success rule on validated values."""
