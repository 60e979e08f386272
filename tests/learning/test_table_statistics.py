"""Table I's statistics at the training seed's level (learning/table_stats.py), the
scene-seed protocol (learning/seed_ranges.py) and how the experiment refuses to break it."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom, fisher_exact
from statsmodels.stats.contingency_tables import StratifiedTable

from gelloforce.learning.experiment import ExperimentConfig, run_experiment, write_table
from gelloforce.learning.seed_ranges import SeedRange, check_disjoint
from gelloforce.learning.table_stats import (
    CONFIDENCE,
    ROLLOUT_INTERVAL,
    SEED_INTERVAL,
    cmh_test,
    design_power,
    power,
    seed_difference,
    summarise_cell,
    table_statistics,
)

POSITION = [(9, 15), (11, 15), (8, 15)]
FORCE = [(14, 15), (13, 15), (15, 15)]
INPUTS = ("position", "position+force")


def test_cmh_matches_statsmodels_on_a_hand_made_three_seed_table() -> None:
    """Three seeds, each a 2x2 table (force row first, success column first)."""
    result = cmh_test(POSITION, FORCE)
    tables = np.array([[[14, 1], [9, 6]], [[13, 2], [11, 4]], [[15, 0], [8, 7]]], float)
    reference = StratifiedTable(tables.transpose(1, 2, 0))
    assert result["p_value"] == pytest.approx(reference.test_null_odds().pvalue)
    assert result["odds_ratio"] == pytest.approx(reference.oddsratio_pooled)
    low, high = reference.oddsratio_pooled_confint(alpha=0.05)
    assert (result["odds_ratio_ci_low"], result["odds_ratio_ci_high"]) == pytest.approx((low, high))
    # Mantel-Haenszel's odds ratio by hand: sum(a d / n) / sum(b c / n); force is better.
    by_hand = sum(t[0, 0] * t[1, 1] / 30 for t in tables) / sum(
        t[0, 1] * t[1, 0] / 30 for t in tables
    )
    assert result["odds_ratio"] == pytest.approx(by_hand) and by_hand > 1
    assert result["strata"] == 3 and result["p_value"] < 0.05


def test_cmh_when_seeds_agree_or_carry_no_information() -> None:
    same = [(10, 15)] * 3
    result = cmh_test(same, same)
    assert result["odds_ratio"] == pytest.approx(1.0) and result["p_value"] == pytest.approx(1.0)
    # Every rollout of both input sets succeeded: there is nothing to test.
    perfect = cmh_test([(15, 15)] * 3, [(15, 15)] * 3)
    assert perfect["p_value"] is None and perfect["odds_ratio"] is None
    # Reversing the arms inverts the odds ratio and keeps the p-value.
    forward, backward = cmh_test(POSITION, FORCE), cmh_test(FORCE, POSITION)
    assert forward["odds_ratio"] * backward["odds_ratio"] == pytest.approx(1.0)
    assert forward["p_value"] == pytest.approx(backward["p_value"])


def test_cell_interval_is_over_seeds_contains_the_mean_and_shrinks_with_seeds() -> None:
    cell = summarise_cell(POSITION)
    assert cell["interval"] == SEED_INTERVAL and cell["confidence"] == CONFIDENCE
    assert cell["mean_rate"] == pytest.approx(np.mean([9 / 15, 11 / 15, 8 / 15]))
    assert cell["ci_low"] < cell["mean_rate"] < cell["ci_high"]
    assert cell["per_seed_rate"] == pytest.approx([9 / 15, 11 / 15, 8 / 15])
    widths = [
        summarise_cell(POSITION * k)["ci_high"] - summarise_cell(POSITION * k)["ci_low"]
        for k in (1, 2, 4)
    ]
    assert widths[0] > widths[1] > widths[2]


def test_one_seed_gives_a_labelled_rollout_level_wilson_interval() -> None:
    from statsmodels.stats.proportion import proportion_confint

    cell = summarise_cell([(16, 20)])
    assert cell["interval"] == ROLLOUT_INTERVAL and "rollout-level" in cell["interval"]
    expected = proportion_confint(16, 20, alpha=0.05, method="wilson")
    assert (cell["ci_low"], cell["ci_high"]) == pytest.approx(expected)
    difference = seed_difference([(16, 20)], [(19, 20)])
    assert difference["mean"] == pytest.approx(0.15) and difference["ci_low"] is None


def test_seed_difference_is_force_minus_position_with_a_t_interval() -> None:
    from scipy import stats

    difference = seed_difference(POSITION, FORCE)
    per_seed = np.array([5, 2, 7]) / 15
    assert difference["per_seed"] == pytest.approx(per_seed)
    assert difference["mean"] == pytest.approx(per_seed.mean())
    low, high = stats.t.interval(0.95, 2, loc=per_seed.mean(), scale=stats.sem(per_seed))
    assert (difference["ci_low"], difference["ci_high"]) == pytest.approx((low, high))
    with pytest.raises(ValueError, match="same seeds"):
        seed_difference(POSITION, FORCE[:2])


def _exact_fisher_power(rate_a: float, rate_b: float, rollouts: int) -> float:
    """Fisher's power with one seed by enumerating every outcome (the reference)."""
    grid = range(rollouts + 1)
    return sum(
        binom.pmf(x, rollouts, rate_a) * binom.pmf(y, rollouts, rate_b)
        for x in grid
        for y in grid
        if fisher_exact([[x, rollouts - x], [y, rollouts - y]])[1] < 0.05
    )


@pytest.mark.parametrize(
    ("rate_a", "rate_b", "rollouts", "issue"),
    [(0.80, 0.95, 20, 0.14), (0.62, 0.93, 20, 0.57), (0.62, 0.93, 45, 0.94)],
)
def test_fisher_power_reproduces_the_known_values(
    rate_a: float, rate_b: float, rollouts: int, issue: float
) -> None:
    """The issue's figures (20 rollouts per arm: ~14 % and ~57 %; 45: ~94 %), and the
    exact values by enumeration (16.8 %, 56.9 %, 93.6 %) within the simulation's error."""
    simulated = power(rate_a, rate_b, 1, rollouts, test="fisher")
    assert simulated == pytest.approx(_exact_fisher_power(rate_a, rate_b, rollouts), abs=0.03)
    assert simulated == pytest.approx(issue, abs=0.04)


def test_cmh_power_grows_with_seeds_and_holds_its_size() -> None:
    one, three = power(0.62, 0.93, 1, 15), power(0.62, 0.93, 3, 15)
    assert one < three and three > 0.9
    assert power(0.8, 0.8, 3, 15) <= 0.07  # no difference: rejects at about alpha or less
    assert power(0.62, 0.93, 3, 15) == power(0.62, 0.93, 3, 15)  # seeded
    # Between-seed spread changes the answer (an option, off by default).
    assert power(0.62, 0.93, 3, 15, seed_sd=1.0) != three
    entry = design_power((0.62, 0.93), 3, 15)
    assert entry["power_cmh"] == three and entry["seeds"] == 3
    with pytest.raises(ValueError, match="test must be"):
        power(0.5, 0.6, 1, 10, test="t")


def test_the_seed_level_answer_has_its_own_power_and_holds_its_size_where_cmh_does_not() -> None:
    """The table's seed-level answer (the difference's interval over seeds excludes 0)
    is what speaks for a new training seed; with 3 seeds it has far less power than the
    rollout-level CMH the design used to state alone (about 51 % against 97 % for the
    paper's 0.62 vs 0.93 at 3 x 15), and unlike CMH it keeps its size when trained
    policies differ from seed to seed."""
    seed_level = power(0.62, 0.93, 3, 15, test="seed_interval")
    cmh = power(0.62, 0.93, 3, 15)
    assert 0.4 < seed_level < 0.62 < 0.9 < cmh
    spread = 1.0  # between-seed sd on the logit scale
    assert power(0.8, 0.8, 3, 15, test="seed_interval", seed_sd=spread) <= 0.07
    assert power(0.8, 0.8, 3, 15, seed_sd=spread) > 0.15  # CMH: far above alpha
    entry = design_power((0.62, 0.93), 3, 15)
    assert entry["power_seed_interval"] == seed_level
    from gelloforce.learning.table_stats import describe_power

    assert "the seed-level interval of the difference excludes 0" in describe_power(entry)
    assert "between-seed sd 0.5 logit" in describe_power(
        design_power((0.62, 0.93), 3, 15, seed_sd=0.5, draws=200)
    )


def test_seed_ranges_must_be_disjoint() -> None:
    demonstrations, report = SeedRange("demonstration", 0, 25), SeedRange("report", 24, 5)
    assert demonstrations.overlaps(report) and not demonstrations.overlaps(SeedRange("x", 25, 3))
    assert not SeedRange("selection", 0, 0).overlaps(demonstrations)  # empty: none
    with pytest.raises(ValueError, match="demonstration seeds 0-24 and report seeds 24-28"):
        check_disjoint([demonstrations, report])
    # Counts imply the ranges: 25 episodes from 0 reach 24, 15 rollouts from 20 start at 20.
    with pytest.raises(ValueError, match="demonstration seeds 0-24 and report seeds 20-34"):
        ExperimentConfig(report_seed_start=20)
    with pytest.raises(ValueError, match="selection seeds 2000-2009 and report seeds"):
        ExperimentConfig(select_rollouts=10, selection_seed_start=2000)
    with pytest.raises(ValueError, match="demonstration seeds 0-599 and selection seeds"):
        ExperimentConfig(episodes=600, select_rollouts=5)
    ranges = ExperimentConfig().seed_ranges()
    assert [(r.start, r.count) for r in ranges] == [(0, 25), (500, 0), (2000, 15)]


def test_the_cli_refuses_overlapping_ranges_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gelloforce.app.cli import main

    out = tmp_path / "x"
    argv = ["experiment", "--out", str(out), "--no-progress-bar"]
    assert main([*argv, "--report-seed-start", "10"]) == 2
    err = capsys.readouterr().err
    assert "demonstration seeds 0-24" in err and "report seeds 10-24" in err
    assert main([*argv, "--select-rollouts", "5", "--selection-seed-start", "2010"]) == 2
    err = capsys.readouterr().err
    assert "selection seeds 2010-2014" in err and "report seeds 2000-2014" in err
    with pytest.raises(SystemExit):
        main([*argv, "--power-rates", "0.5"])
    assert not out.exists()


def test_a_folder_made_with_other_seed_ranges_is_not_resumed(tmp_path: Path) -> None:
    """Its evaluations are on other scenes: refused before any stage runs, as training
    refuses to resume a run with other settings. A folder saved before the ranges were
    configurable evaluated on the development seeds (1000...)."""
    config = ExperimentConfig(tasks=("nut_assembly",), episodes=2, rollouts=1, seeds=1)
    legacy = {
        k: v
        for k, v in asdict(config).items()
        if k not in ("demo_seed_start", "selection_seed_start", "report_seed_start")
    }
    (tmp_path / "experiment_config.json").write_text(json.dumps(legacy))
    with pytest.raises(ValueError, match="report seed 1000 -> report seed 2000"):
        run_experiment(config, tmp_path, progress=False)
    changed = {**asdict(config), "rollouts": 3}
    (tmp_path / "experiment_config.json").write_text(json.dumps(changed))
    with pytest.raises(ValueError, match="cannot resume .*report seeds 2000-2002"):
        run_experiment(config, tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["experiment_config.json"]


def test_table_csv_and_figure_carry_the_seed_level_columns(tmp_path: Path) -> None:
    config = ExperimentConfig(seeds=3, rollouts=15, diagnostic=True)
    counts = {"nut_assembly": {"position": POSITION, "position+force": FORCE}}
    counts["nut_assembly"]["diagnostic"] = [(15, 15)] * 3
    statistics = table_statistics(counts, INPUTS)
    markdown = write_table(statistics, config, tmp_path, design_power((0.62, 0.93), 3, 15))
    assert "t interval over the training seeds" in markdown
    assert "report seeds 2000-2014" in markdown and "development seeds 1000-1019" in markdown
    assert "CMH p" in markdown and "(treats rollouts as independent)" in markdown
    assert "power to detect 62 % vs 93 %" in markdown
    rows = list(csv.DictReader((tmp_path / "table1.csv").open()))
    force = next(r for r in rows if r["inputs"] == "position+force")
    cmh = statistics["nut_assembly"]["comparison"]["cmh"]
    assert float(force["cmh_p"]) == pytest.approx(cmh["p_value"], rel=1e-3)
    assert float(force["diff_mean_pct"]) == pytest.approx(100 * 14 / 45, abs=0.1)
    assert force["interval"] == SEED_INTERVAL and force["report_seeds"] == "2000-2014"
    position = next(r for r in rows if r["inputs"] == "position")
    assert position["cmh_p"] == "" and float(position["ci_low_pct"]) < 60.0
    assert (tmp_path / "table1.png").stat().st_size > 1000


def test_a_report_on_development_seeds_says_it_is_not_held_out(tmp_path: Path) -> None:
    config = ExperimentConfig(seeds=1, rollouts=20, report_seed_start=1000)
    statistics = table_statistics({"door_opening": {"position": [(18, 20)]}}, INPUTS)
    markdown = write_table(statistics, config, tmp_path)
    assert "not held out" in markdown and "rollout-level" in markdown


def test_a_selection_needs_at_least_one_snapshot() -> None:
    """Refused up front (it divided by zero when the training stage spaced them)."""
    with pytest.raises(ValueError, match="snapshots must be >= 1"):
        ExperimentConfig(select_rollouts=10, snapshots=0)


def test_a_ceiling_gives_rollout_level_intervals_not_a_certainty(tmp_path: Path) -> None:
    """Every rollout of both arms succeeds (the drawer in table1_cpu_v6): the seeds show
    no spread, so a t interval would be [100, 100] and the difference [+0, +0], certainty
    45 rollouts per arm cannot give. The pooled rollouts' Wilson and Newcombe intervals
    are given instead, marked, and the CMH's blank is explained."""
    from statsmodels.stats.proportion import confint_proportions_2indep, proportion_confint

    from gelloforce.learning.table_stats import NO_SPREAD_DIFFERENCE, NO_SPREAD_INTERVAL

    ceiling = [(15, 15)] * 3
    cell = summarise_cell(ceiling)
    assert cell["interval"] == NO_SPREAD_INTERVAL and "rollout-level" in cell["interval"]
    low, high = proportion_confint(45, 45, alpha=0.05, method="wilson")
    assert (cell["ci_low"], cell["ci_high"]) == pytest.approx((low, high))
    assert cell["ci_low"] < 0.93 < cell["ci_high"] == pytest.approx(1.0)  # 0.93 not excluded
    difference = seed_difference(ceiling, ceiling)
    assert difference["interval"] == NO_SPREAD_DIFFERENCE
    expected = confint_proportions_2indep(45, 45, 45, 45, method="newcomb", compare="diff")
    assert (difference["ci_low"], difference["ci_high"]) == pytest.approx(expected)
    assert difference["ci_low"] < 0 < difference["ci_high"]
    # Seeds that do differ keep the seed-level interval.
    assert summarise_cell(POSITION)["interval"] == SEED_INTERVAL

    config = ExperimentConfig(seeds=3, rollouts=15)
    statistics = table_statistics({"drawer_opening": {i: ceiling for i in INPUTS}}, INPUTS)
    markdown = write_table(statistics, config, tmp_path)
    assert "100.0 [92.1, 100.0] †" in markdown and "+0.0 [-7.9, +7.9] †" in markdown
    assert "—: no information" in markdown and "marked †" in markdown
