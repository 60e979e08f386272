"""How long an experiment has left, from the rates its stages were measured at.

Each stage reports its units (episodes recorded, training steps, rollout ticks) on the
:class:`~gelloforce.learning.backends.board.StageBoard`. The estimator remembers when it
first saw each running stage and at which step, so a rate is units per second *since
then* (a resumed training that starts at step 3000 is not mistaken for a fast one).
A stage not yet started is assumed to be like the others of its kind (their median total
and rate). Legs run ``parallel`` at a time, so their remaining time is shared among
that many processes. Until a kind has a measured rate its stages are "unknown" and the
estimate says so rather than guessing.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from gelloforce.learning.backends.board import FINAL_STATES

#: Seconds a stage must have run since first seen before its rate counts.
MIN_RATE_WINDOW_S = 5.0


@dataclass
class Estimate:
    """Remaining wall time (None: not known yet) and what it leaves out."""

    eta_s: float | None
    stages_done: int
    stages_total: int
    unknown_kinds: list[str] = field(default_factory=list)
    running: list[str] = field(default_factory=list)
    """``"<key> <step>/<total>"`` for each running stage."""

    def text(self) -> str:
        if self.eta_s is None:
            return "ETA: after the first " + " and ".join(self.unknown_kinds or ["stage"])
        extra = (
            f" (+ {', '.join(self.unknown_kinds)} not measured yet)" if self.unknown_kinds else ""
        )
        return f"ETA {format_duration(self.eta_s)}{extra}"


def format_duration(seconds: float) -> str:
    minutes = int(round(seconds / 60))
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min" if hours else f"{minutes} min"


class EtaEstimator:
    """Feed it the board's stages now and then (:meth:`update`); it returns an Estimate."""

    def __init__(self, parallel: int = 1) -> None:
        self.parallel = max(parallel, 1)
        self._first: dict[str, tuple[float, int]] = {}
        self._rate: dict[str, float] = {}

    def update(self, stages: Sequence[Mapping[str, Any]], now: float | None = None) -> Estimate:
        now = time.time() if now is None else now
        totals: dict[str, list[int]] = {}
        for s in stages:
            if s.get("total"):
                totals.setdefault(s["kind"], []).append(int(s["total"]))
            if s["state"] != "running" or s.get("step") is None:
                continue
            t0, step0 = self._first.setdefault(s["key"], (now, int(s["step"])))
            if now - t0 >= MIN_RATE_WINDOW_S and int(s["step"]) > step0:
                self._rate[s["key"]] = (int(s["step"]) - step0) / (now - t0)
        rates_by_kind: dict[str, list[float]] = {}
        for s in stages:
            if s["key"] in self._rate:
                rates_by_kind.setdefault(s["kind"], []).append(self._rate[s["key"]])
        kind_rates = {k: statistics.median(v) for k, v in rates_by_kind.items()}
        kind_totals = {k: statistics.median(v) for k, v in totals.items()}
        remaining = {"record": 0.0, "legs": 0.0}
        unknown: set[str] = set()
        running: list[str] = []
        for s in stages:
            if s["state"] in FINAL_STATES:
                continue
            kind = s["kind"]
            left: int | None
            if s["state"] == "running" and s.get("step") is not None and s.get("total"):
                running.append(f"{s['key']} {s['step']}/{s['total']}")
                left = int(s["total"]) - int(s["step"])
            else:
                typical = kind_totals.get(kind)
                left = None if typical is None else int(typical)
            rate = self._rate.get(s["key"]) or kind_rates.get(kind)
            if left is None or not rate:
                unknown.add(kind)
                continue
            remaining["record" if kind == "record" else "legs"] += left / rate
        done = sum(1 for s in stages if s["state"] in FINAL_STATES)
        only_unknown = unknown and not any(remaining.values())
        eta = None if only_unknown else remaining["record"] + remaining["legs"] / self.parallel
        return Estimate(eta, done, len(stages), sorted(unknown), running)
