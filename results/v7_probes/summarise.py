"""Print the probe's table: successes, Wilson 95 % intervals, exact McNemar on the
paired development seeds (python results/v7_probes/summarise.py)."""

import json
from pathlib import Path

from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.proportion import proportion_confint

HERE = Path(__file__).parent
ARMS = ("v6_6k_last", "v6_6k_selected", "12k_last", "nomiss_6k_last")
#: The probes' arms, each paired with v6's two on the same seeds.
PROBES = ("12k_last", "nomiss_6k_last")

for task in ("door_opening", "nut_assembly"):
    outcomes = {}
    for arm in ARMS:
        path = HERE / "eval" / f"{task}__{arm}.json"
        if path.is_file():
            rollouts = json.loads(path.read_text())["rollouts"]
            outcomes[arm] = {r["seed"]: bool(r["success"]) for r in rollouts}
    for arm, by_seed in outcomes.items():
        k, n = sum(by_seed.values()), len(by_seed)
        low, high = proportion_confint(k, n, method="wilson")
        print(
            f"{task:13s} {arm:15s} {k:2d}/{n} = {100 * k / n:5.1f} % [{100 * low:.1f}, {100 * high:.1f}]"
        )
    for probe in PROBES:
        if probe not in outcomes:
            continue
        for base in ("v6_6k_last", "v6_6k_selected"):
            if base not in outcomes:
                continue
            seeds = sorted(outcomes[probe])
            a, b = outcomes[base], outcomes[probe]
            table = [
                [sum(a[s] and b[s] for s in seeds), sum(a[s] and not b[s] for s in seeds)],
                [sum(b[s] and not a[s] for s in seeds), sum(not a[s] and not b[s] for s in seeds)],
            ]
            p = mcnemar(table, exact=True).pvalue
            print(
                f"{task:13s} {probe} vs {base}: only {probe} {table[1][0]}, only {base} "
                f"{table[0][1]}, exact McNemar p = {p:.3f}"
            )
