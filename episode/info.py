"""Summary of a dataset directory, for ``gelloforce dataset info DIR`` and the web pages."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np

from gelloforce.episode import checksum, layout
from gelloforce.episode.metadata import measured_rate_hz, rows_rate_hz
from gelloforce.episode.reader import (
    DamagedEpisodeError,
    IncompleteEpisodeError,
    list_episodes,
    list_invalid_episodes,
    list_partial_episodes,
    read_metadata,
    verify_episode,
)


@dataclass(frozen=True)
class EpisodeSummary:
    """What one finished episode contributes to the dataset summary."""

    name: str
    num_steps: int
    duration_s: float
    success: bool
    task: str | None
    controller: str | None
    k_f: float | None
    rate_hz: float | None = None
    """The rate the recording asked its rows to come at (``record_hz``, else the loop's
    ``rate_hz``: ``episode.metadata.rows_rate_hz``)."""
    measured_rate_hz: float | None = None
    """Rows per second by the timestamps (older files: from steps and duration)."""

    @property
    def missed_rate(self) -> bool:
        """Whether the rows came more than :data:`RATE_TOLERANCE` slower than asked."""
        if self.rate_hz is None or self.measured_rate_hz is None:
            return False
        return self.measured_rate_hz < (1.0 - RATE_TOLERANCE) * self.rate_hz


#: How far below its ``rate_hz`` an episode's measured rate may be before ``dataset
#: info`` flags it (timer jitter alone stays well within 5 %).
RATE_TOLERANCE = 0.05


@dataclass(frozen=True)
class DatasetInfo:
    """Aggregate facts about the finished episodes of a directory."""

    directory: str
    num_episodes: int
    total_steps: int
    lengths: list[int]
    durations_s: list[float]
    success_rate: float | None
    """Fraction of successful episodes; None for an empty dataset."""
    cameras: dict[str, list[int]]
    """Camera -> [H, W]; cameras differing between episodes are listed as the first seen."""
    tasks: dict[str, int]
    controllers: dict[str, int]
    k_f_values: list[float]
    rate_hz: list[float]
    """The rates the recordings asked for; the real ones are ``measured_rate_hz``."""
    partial_files: list[str]
    invalid_files: list[str]
    episodes: list[EpisodeSummary]
    damaged_files: dict[str, str] = field(default_factory=dict)
    """File name -> one-line reason; damaged episodes are not counted above."""
    verified: list[str] | None = None
    """With ``verify``: the episodes whose checksums were checked (older ones have none)."""
    measured_rate_hz: list[float] = field(default_factory=list)
    """min, mean, max of the episodes' measured rates (empty: no episode has one)."""
    missed_rate: list[str] = field(default_factory=list)
    """Episodes whose rows came more than 5 % slower than their ``rate_hz``."""

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    def format(self) -> str:
        """Human-readable multi-line summary."""
        lines = [f"dataset {self.directory}: {self.num_episodes} episodes"]
        if self.num_episodes:
            lengths = np.asarray(self.lengths)
            durations = np.asarray(self.durations_s)
            lines += [
                f"  steps: {self.total_steps} total, length min/mean/max "
                f"{lengths.min()}/{lengths.mean():.1f}/{lengths.max()}",
                f"  duration: mean {durations.mean():.2f} s, total {durations.sum():.1f} s",
                f"  success rate: {self.success_rate:.0%}",
                "  cameras: "
                + (", ".join(f"{c} {h}x{w}" for c, (h, w) in self.cameras.items()) or "none"),
                f"  tasks: {self.tasks}",
                f"  controllers: {self.controllers}",
                f"  k_f: {self.k_f_values}",
                f"  rate_hz: {self.rate_hz} asked",
            ]
            if self.measured_rate_hz:
                low, mean, high = self.measured_rate_hz
                lines.append(
                    f"  measured rate: {mean:.1f} Hz mean (min {low:.1f}, max {high:.1f}) "
                    "by the timestamps"
                )
            if self.missed_rate:
                lines.append(
                    f"  SLOW: {len(self.missed_rate)} episode(s) recorded below the rate they "
                    f"asked for (the loop missed its rate): {', '.join(self.missed_rate[:5])}"
                    + (" ..." if len(self.missed_rate) > 5 else "")
                )
        if self.partial_files:
            lines.append(f"  partial (ignored): {', '.join(self.partial_files)}")
        if self.invalid_files:
            lines.append(f"  invalid (ignored): {', '.join(self.invalid_files)}")
        if self.verified is not None:
            unchecked = self.num_episodes - len(self.verified)
            lines.append(
                f"  verified: {len(self.verified)} episodes match their checksums"
                + (f", {unchecked} written without checksums (read in full)" if unchecked else "")
            )
        for reason in self.damaged_files.values():
            lines.append(f"  DAMAGED: {reason}")
        return "\n".join(lines)


def _spread(values: list[float | None]) -> list[float]:
    known = [v for v in values if v is not None]
    return [min(known), float(np.mean(known)), max(known)] if known else []


def _summarise(path: Path) -> tuple[EpisodeSummary, dict[str, list[int]], object]:
    with h5py.File(path, "r") as file:
        # The cheap checks even without --verify: metadata digest and the dataset list.
        metadata_json = file.attrs[layout.ATTR_METADATA_JSON]
        required = checksum.checksums_required(file.attrs.get(layout.ATTR_FORMAT_VERSION, 1))
        try:
            checksum.verify_structure(file, metadata_json, required=required)
        except checksum.ChecksumMismatch as exc:
            raise DamagedEpisodeError(f"{path}: {exc.dataset} is damaged: {exc.reason}") from None
        metadata = read_metadata(file)
        cameras = {}
        if layout.IMAGES_GROUP in file:
            for cam, dataset in file[layout.IMAGES_GROUP].items():
                cameras[cam] = [int(dataset.shape[1]), int(dataset.shape[2])]
        num_steps = int(file[layout.QPOS].shape[0])
    k_f = metadata.get("k_f")
    duration_s = float(metadata.get("duration_s", 0.0))
    rate = rows_rate_hz(metadata)  # not the loop's rate_hz: it may keep one tick in ten
    measured = metadata.get("measured_rate_hz")
    if not isinstance(measured, int | float):  # written before the field
        measured = measured_rate_hz(num_steps, duration_s)
    summary = EpisodeSummary(
        name=path.name,
        num_steps=num_steps,
        duration_s=duration_s,
        success=bool(metadata.get("success", False)),
        task=metadata.get("task"),
        controller=metadata.get("controller"),
        k_f=float(k_f) if isinstance(k_f, int | float) else None,
        rate_hz=rate,
        measured_rate_hz=None if measured is None else float(measured),
    )
    return summary, cameras, rate


def dataset_info(directory: str | os.PathLike[str], *, verify: bool = False) -> DatasetInfo:
    """Summarise the finished episodes of ``directory`` (partial files reported apart).

    Args:
        verify: read every dataset of every episode and check its checksum; damaged
            episodes are listed in ``damaged_files`` instead of being summarised.

    Raises:
        FileNotFoundError: the directory does not exist.
    """
    root = Path(directory)
    summaries: list[EpisodeSummary] = []
    cameras: dict[str, list[int]] = {}
    rates: set[float] = set()
    damaged: dict[str, str] = {}
    verified: list[str] = []
    for path in list_episodes(root):
        try:
            if verify and verify_episode(path):
                verified.append(path.name)
            summary, episode_cameras, rate = _summarise(path)
        except IncompleteEpisodeError as exc:
            damaged[path.name] = str(exc)
            continue
        except Exception as exc:
            damaged[path.name] = f"{path}: damaged ({type(exc).__name__}: {exc})"
            continue
        summaries.append(summary)
        for cam, hw in episode_cameras.items():
            cameras.setdefault(cam, hw)
        if isinstance(rate, int | float):
            rates.add(float(rate))
    successes = sum(s.success for s in summaries)
    return DatasetInfo(
        directory=str(root),
        num_episodes=len(summaries),
        total_steps=sum(s.num_steps for s in summaries),
        lengths=[s.num_steps for s in summaries],
        durations_s=[s.duration_s for s in summaries],
        success_rate=successes / len(summaries) if summaries else None,
        cameras=cameras,
        tasks=dict(Counter(s.task for s in summaries if s.task is not None)),
        controllers=dict(Counter(s.controller for s in summaries if s.controller is not None)),
        k_f_values=sorted({s.k_f for s in summaries if s.k_f is not None}),
        rate_hz=sorted(rates),
        measured_rate_hz=_spread([s.measured_rate_hz for s in summaries]),
        missed_rate=[s.name for s in summaries if s.missed_rate],
        partial_files=[p.name for p in list_partial_episodes(root)],
        invalid_files=[p.name for p in list_invalid_episodes(root)],
        episodes=summaries,
        damaged_files=damaged,
        verified=verified if verify else None,
    )
