"""The experiment's scene-seed protocol: disjoint, named ranges of simulator seeds.

A scene seed fixes a simulated scene (object poses, the expert's choices). Table I is
only an estimate of success on *new* scenes if the scenes it reports were never used to
make a choice: not to record the demonstrations (nor the validation split, a subset of
them), not to choose a run's policy by rollouts, and not by a person developing the
recipe. Three ranges, disjoint by construction (see docs/learning.md, "Seed protocol"):

- ``demonstrations``: ``demo_seed_start`` and the next ``episodes`` seeds;
- ``selection``: ``selection_seed_start`` and the next ``select_rollouts`` (empty when
  policies are not chosen by rollouts);
- ``report``: ``report_seed_start`` and the next ``rollouts``: Table I's evaluation.

Training seeds (``seed0``, ``seed1``, ...) seed the network's initialisation and the
train/validation split, not scenes: they are another RNG and not part of this check.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

#: Defaults. Report seeds start at 2000: 1000-1019, the evaluation seeds of the runs
#: up to v4, chose the ensemble decay, the door expert's swing target and the cpu
#: preset, so they are development seeds now (:data:`DEVELOPMENT_SEEDS`).
DEMO_SEED_START = 0
SELECTION_SEED_START = 500
REPORT_SEED_START = 2000

#: Where each range started in experiments saved before the ranges were configurable.
LEGACY_SEED_STARTS: Mapping[str, int] = {
    "demo_seed_start": 0,
    "selection_seed_start": 500,
    "report_seed_start": 1000,
}


@dataclass(frozen=True)
class SeedRange:
    """``count`` consecutive scene seeds from ``start``, under a name for messages."""

    name: str
    start: int
    count: int

    def __post_init__(self) -> None:
        if self.start < 0 or self.count < 0:
            raise ValueError(f"{self.name} seeds: start and count must be >= 0, got {self}")

    @property
    def stop(self) -> int:
        """One past the last seed."""
        return self.start + self.count

    def overlaps(self, other: SeedRange) -> bool:
        """Whether a seed lies in both (an empty range overlaps nothing)."""
        return (
            self.count > 0
            and other.count > 0
            and max(self.start, other.start) < min(self.stop, other.stop)
        )

    def __str__(self) -> str:
        if self.count == 0:
            return f"{self.name} seeds: none"
        if self.count == 1:
            return f"{self.name} seed {self.start}"
        return f"{self.name} seeds {self.start}-{self.stop - 1}"

    def to_dict(self) -> dict[str, int]:
        """JSON form for the report: ``stop`` exclusive, as in ``range``."""
        return {"start": self.start, "stop": self.stop, "count": self.count}


#: The evaluation seeds of the development runs (results/table1_cpu_v4/README.md):
#: a report on them is not held out.
DEVELOPMENT_SEEDS = SeedRange("development", 1000, 20)


def check_disjoint(ranges: Sequence[SeedRange]) -> None:
    """Refuse ranges that share a seed: a reported scene seen by a choice is not held out.

    Raises:
        ValueError: naming the first two ranges that overlap.
    """
    for first, second in combinations(ranges, 2):
        if first.overlaps(second):
            raise ValueError(
                f"{first} and {second} overlap: the demonstration, selection and report "
                "seed ranges must be disjoint (move one with --demo-seed-start, "
                "--selection-seed-start or --report-seed-start)"
            )


def range_differences(saved: Sequence[SeedRange], current: Sequence[SeedRange]) -> list[str]:
    """``"saved -> current"`` for each range that differs: an experiment folder's
    artefacts belong to the ranges they were made with."""
    return [f"{old} -> {new}" for old, new in zip(saved, current, strict=True) if old != new]


def seed_ranges_of(settings: Mapping[str, Any]) -> tuple[SeedRange, SeedRange, SeedRange]:
    """(demonstrations, selection, report) of an experiment's settings: an
    :class:`~gelloforce.learning.experiment.ExperimentConfig` as a dict, or one read back
    from an experiment folder (a key it lacks: its :data:`LEGACY_SEED_STARTS` value)."""

    def start(key: str) -> int:
        return int(settings.get(key, LEGACY_SEED_STARTS[key]))

    return (
        SeedRange("demonstration", start("demo_seed_start"), int(settings["episodes"])),
        SeedRange(
            "selection", start("selection_seed_start"), int(settings.get("select_rollouts", 0))
        ),
        SeedRange("report", start("report_seed_start"), int(settings["rollouts"])),
    )
