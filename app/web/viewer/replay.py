"""An episode played back in the 3D view at its own timestamps: where it is, and its end.

The viewer's thread asks :meth:`Replay.frame` for the frame due now; the web side reads
:meth:`Replay.status` for the operator page's progress bar. One replay plays at a time
(:class:`ReplayBusyError`), and a replay ends by itself after its last frame or when
stopped; the live view resumes then.
"""

from __future__ import annotations

import bisect
import time
from dataclasses import dataclass, field
from pathlib import Path

ARM_DOF = 7


class ReplayBusyError(RuntimeError):
    """A replay is already playing (stop it first)."""


@dataclass
class Replay:
    """The frames of one episode (follower and leader arm joints at times from 0 s)."""

    name: str
    t_s: list[float]
    q_follower: list[list[float]]
    q_leader: list[list[float]]
    started: float = field(default_factory=time.monotonic)
    index: int = 0
    #: Recorded seconds per wall second: below 1 a slow motion (a grasp, a contact).
    speed: float = 1.0

    def __post_init__(self) -> None:
        if not 0.01 <= self.speed <= 10.0:
            raise ValueError(f"replay speed must be in [0.01, 10], got {self.speed}")

    @classmethod
    def load(cls, path: Path, name: str, speed: float = 1.0) -> Replay:
        from gelloforce.episode.reader import load_episode

        episode = load_episode(path, load_images=False)
        if episode.num_steps == 0:
            raise ValueError(f"episode {name} has no steps to replay")
        t = episode.timestamp_s - episode.timestamp_s[0]
        return cls(
            name=name,
            t_s=[float(v) for v in t],
            q_follower=episode.follower_qpos[:, :ARM_DOF].tolist(),
            q_leader=episode.qpos[:, :ARM_DOF].tolist(),
            speed=speed,
        )

    @property
    def steps(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        return self.t_s[-1]

    def elapsed_s(self, now: float | None = None) -> float:
        """Recorded seconds played so far."""
        return ((time.monotonic() if now is None else now) - self.started) * self.speed

    def frame(self, now: float | None = None) -> tuple[list[float], list[float]] | None:
        """(follower, leader) joints due at ``now``; None once the last frame is past."""
        elapsed = self.elapsed_s(now)
        if elapsed > self.duration_s:
            self.index = self.steps - 1
            return None
        self.index = max(bisect.bisect_right(self.t_s, elapsed) - 1, 0)
        return self.q_follower[self.index], self.q_leader[self.index]

    def status(self) -> dict[str, object]:
        return {
            "playing": True,
            "name": self.name,
            "step": self.index + 1,
            "steps": self.steps,
            "t_s": min(self.elapsed_s(), self.duration_s),
            "duration_s": self.duration_s,
            "speed": self.speed,
        }


#: What :meth:`Viewer.replay_status` says when nothing plays.
IDLE: dict[str, object] = {"playing": False}
