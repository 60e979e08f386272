"""Faults a test or a demo injects into one servo's replies (or its supply).

A :class:`FaultSpec` is the declarative form (``gelloforce virtual-gello --fault ...``);
:class:`ServoFaults` is one servo's fault state, applied to every status packet it sends.
Latched hardware errors (a brown-out) are the emulated servo's own state, not these.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from enum import StrEnum


class FaultKind(StrEnum):
    """Faults a test or a demo can inject into one servo."""

    DROP_REPLIES = "drop_replies"
    CORRUPT_CRC = "corrupt_crc"
    SILENCE = "silence"
    UNSILENCE = "unsilence"
    BROWN_OUT = "brown_out"


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``count`` next replies, or each reply with ``probability`` (not both)."""

    kind: FaultKind
    servo_id: int
    count: int | None = None
    probability: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FaultKind(self.kind))
        if self.count is not None and self.probability is not None:
            raise ValueError("give count or probability, not both")
        if self.count is not None and self.count < 0:
            raise ValueError(f"count must be >= 0, got {self.count}")
        if self.probability is not None and not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"probability must be in [0, 1], got {self.probability}")


@dataclass
class ServoFaults:
    """The injected communication faults of one servo."""

    drop_count: int = 0
    drop_probability: float = 0.0
    corrupt_count: int = 0
    corrupt_probability: float = 0.0
    silenced: bool = False

    def reset(self) -> None:
        """No injected fault any more."""
        self.drop_count = self.corrupt_count = 0
        self.drop_probability = self.corrupt_probability = 0.0
        self.silenced = False

    def drop(self, count: int | None, probability: float | None) -> None:
        """Lose the next ``count`` replies (default 1), or each with ``probability``."""
        if probability is not None:
            self.drop_probability = probability
        else:
            self.drop_count = 1 if count is None else count

    def corrupt(self, count: int | None, probability: float | None) -> None:
        """Flip the CRC of the next ``count`` replies (default 1), or each with ``probability``."""
        if probability is not None:
            self.corrupt_probability = probability
        else:
            self.corrupt_count = 1 if count is None else count

    def apply(self, packet: bytes, rng: random.Random) -> bytes:
        """The bytes that reach the host of a status packet (or segment) this servo sends."""
        if self.silenced:
            return b""
        if self.drop_count > 0:
            self.drop_count -= 1
            return b""
        if self.drop_probability and rng.random() < self.drop_probability:
            return b""
        corrupt = False
        if self.corrupt_count > 0:
            self.corrupt_count -= 1
            corrupt = True
        elif self.corrupt_probability and rng.random() < self.corrupt_probability:
            corrupt = True
        if corrupt:
            packet = packet[:-1] + bytes((packet[-1] ^ 0xFF,))
        return packet
