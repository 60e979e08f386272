"""Measure a scripted expert's success rate over seeds, through the full simulated rig.

    python -m sim.experts.evaluate --task nut_assembly --seeds 0-24
    python -m sim.experts.evaluate --task door_opening --seeds 0,3,7 --min-success-rate 0.9

Prints one line per episode and a summary (success rate, mean duration, recoveries);
exits 1 when the rate is below ``--min-success-rate``. ``gelloforce record`` records
datasets; this only measures, so it writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from gelloforce.control.loop import LoopConfig
from gelloforce.sim.experts.runner import EpisodeOutcome


def parse_seeds(text: str) -> list[int]:
    """``"0-24"``, ``"3,5,9"`` or a mix (``"0-4,10"``) -> sorted unique seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                low, high = (int(v) for v in part.split("-", 1))
                if low > high:
                    raise ValueError
                seeds.update(range(low, high + 1))
            else:
                seeds.add(int(part))
        except ValueError:
            raise ValueError(
                f"bad seed list {text!r}: use non-negative integers and ranges like 0-24"
            ) from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"bad seed list {text!r}: need at least one seed, all >= 0")
    return sorted(seeds)


@dataclass(frozen=True)
class Summary:
    """Aggregate of a batch of episodes."""

    episodes: int
    successes: int
    mean_duration_s: float
    episodes_with_recovery: int
    recoveries: int

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0


def summarize(outcomes: Sequence[EpisodeOutcome]) -> Summary:
    n = len(outcomes)
    return Summary(
        episodes=n,
        successes=sum(o.success for o in outcomes),
        mean_duration_s=sum(o.duration_s for o in outcomes) / n if n else 0.0,
        episodes_with_recovery=sum(o.recoveries > 0 for o in outcomes),
        recoveries=sum(o.recoveries for o in outcomes),
    )


def iter_episodes(
    task: str,
    seeds: Sequence[int],
    controller: str = LoopConfig.controller,
    k_f: float = LoopConfig.k_f,
) -> Iterator[EpisodeOutcome]:
    """One rig for the batch (reset per episode, as the recorder does), one episode per seed."""
    from gelloforce.sim.experts import make_expert
    from gelloforce.sim.experts.runner import run_episode
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    expert = make_expert(task)
    rig = build_sim_rig(SimRigConfig(task=task, seed=int(seeds[0])))
    try:
        for seed in seeds:
            yield run_episode(rig, expert, int(seed), controller=controller, k_f=k_f)
    finally:
        rig.close()


def main(argv: Sequence[str] | None = None) -> int:
    from gelloforce.sim.experts import EXPERTS

    parser = argparse.ArgumentParser(
        prog="python -m sim.experts.evaluate",
        description="Success rate of a scripted expert through the simulated rig.",
        epilog="example: python -m sim.experts.evaluate --task nut_assembly --seeds 0-24",
    )
    parser.add_argument("--task", required=True, choices=sorted(EXPERTS))
    parser.add_argument("--seeds", default="0-24", help="e.g. 0-24 or 1,4,9 (default 0-24)")
    parser.add_argument("--controller", default=LoopConfig.controller)
    parser.add_argument("--k-f", type=float, default=LoopConfig.k_f)
    parser.add_argument("--min-success-rate", type=float, default=0.0)
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        parser.error(str(exc))
    outcomes = []
    for outcome in iter_episodes(args.task, seeds, args.controller, args.k_f):
        outcomes.append(outcome)
        seed = outcome.seed
        recovered = f" recoveries={outcome.recoveries}" if outcome.recoveries else ""
        print(
            f"seed {seed:3d}: {'success' if outcome.success else 'FAILED '} "
            f"{outcome.duration_s:5.1f} s{recovered}",
            flush=True,
        )
    s = summarize(outcomes)
    print(
        f"{args.task}: success {s.successes}/{s.episodes} = {100 * s.success_rate:.0f} %, "
        f"mean duration {s.mean_duration_s:.1f} s, recoveries in "
        f"{s.episodes_with_recovery} episodes ({s.recoveries} in all)"
    )
    return 0 if s.success_rate >= args.min_success_rate else 1


if __name__ == "__main__":
    sys.exit(main())
