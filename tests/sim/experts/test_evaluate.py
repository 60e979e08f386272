"""Seed parsing and batch summaries of the success-rate tool (sim/experts/evaluate.py)."""

from __future__ import annotations

import pytest

from gelloforce.sim.experts.evaluate import main, parse_seeds, summarize
from gelloforce.sim.experts.runner import EpisodeOutcome


def _outcome(seed: int, success: bool, recoveries: int = 0) -> EpisodeOutcome:
    return EpisodeOutcome(
        task="nut_assembly",
        seed=seed,
        success=success,
        duration_s=10.0 + seed,
        recoveries=recoveries,
        gave_up=False,
        timed_out=False,
        phases=(),
    )


def test_parse_seeds_accepts_ranges_and_lists() -> None:
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("7,3,3, 1-2") == [1, 2, 3, 7]
    for bad in ("", "a", "5-1", "-3", "1,,2"):
        with pytest.raises(ValueError, match="seed list"):
            parse_seeds(bad)


def test_summary_counts_successes_durations_and_recoveries() -> None:
    s = summarize([_outcome(0, True), _outcome(1, False, 2), _outcome(2, True, 1)])
    assert (s.episodes, s.successes) == (3, 2)
    assert s.success_rate == pytest.approx(2 / 3)
    assert s.mean_duration_s == pytest.approx(11.0)
    assert (s.episodes_with_recovery, s.recoveries) == (2, 3)


def test_cli_rejects_a_bad_seed_list(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--task", "nut_assembly", "--seeds", "x"])
    assert exc.value.code == 2
    assert "seed list" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_cli_runs_an_episode_and_reports(capsys) -> None:
    assert main(["--task", "nut_assembly", "--seeds", "4", "--min-success-rate", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "seed   4: success" in out and "success 1/1 = 100 %" in out


def test_a_fault_in_one_episode_does_not_block_the_next():
    """An episode that ends in a latched fault (a collision) must not refuse the next one."""
    from gelloforce.sim.demonstrations import make_loop
    from gelloforce.sim.episode_runner import run_episode
    from gelloforce.sim.experts import make_expert
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    rig = build_sim_rig(SimRigConfig(task="nut_assembly", seed=0))
    loop = make_loop(rig, "fp", 0.015, 50.0)
    loop.safety.fault = "external torque 99.5 Nm on joint 1 exceeds 60 Nm (collision)"
    expert = make_expert("nut_assembly", 0)
    expert.max_duration_s = 1.0
    result = run_episode(rig, loop, expert, seed=0)
    assert result.fault is None and result.steps > 0
    rig.close()
