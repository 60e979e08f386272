"""`gelloforce record`, `dataset info` and `replay` end to end (one scripted episode)."""

from __future__ import annotations

import json

from gelloforce.app.cli import main


def test_record_info_replay(tmp_path, capsys):
    out = tmp_path / "nut"
    rc = main(
        [
            "record",
            "--task",
            "nut_assembly",
            "--episodes",
            "1",
            "--operator",
            "scripted",
            "--controller",
            "fp",
            "--cameras",
            "wrist:24x32",
            "--out",
            str(out),
            "--no-progress-bar",
        ]
    )
    printed = capsys.readouterr().out
    assert rc == 0
    assert "success rate 1/1 = 100%" in printed
    summary = json.loads((out / "recording_summary.json").read_text())
    assert summary["outcomes"] == [True]

    assert main(["dataset", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "1" in info and "wrist" in info

    assert main(["replay", str(out / "episode_0.hdf5")]) == 0
    replay = capsys.readouterr().out
    assert "joint tracking error" in replay
    rms = [float(v) for v in replay.split("rms")[1].splitlines()[0].split()]
    assert max(rms) < 0.05  # the follower reproduces what it did during the demonstration

    # The recorded actions as hand targets, through GELLO, the bus and the FP loop: the path
    # a policy's outputs take. An exact copy of the demonstration must still succeed.
    assert main(["replay", "--through-loop", str(out / "episode_0.hdf5")]) == 0
    through = capsys.readouterr().out
    assert "fault: none" in through
    assert "(fp, k_f 0.015, 50 Hz, as recorded)" in through
    assert "replay success: True" in through

    # Re-running finishes the dataset instead of starting over: seed 0 is kept.
    assert (
        main(
            [
                "record",
                "--task",
                "nut_assembly",
                "--episodes",
                "1",
                "--out",
                str(out),
                "--no-progress-bar",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.glob("*.hdf5")) == ["episode_0.hdf5"]


def test_record_refuses_bad_input(tmp_path, capsys):
    assert main(["record", "--task", "juggling", "--episodes", "1", "--out", str(tmp_path)]) == 2
    assert "no scripted expert" in capsys.readouterr().err
    assert (
        main(["record", "--task", "nut_assembly", "--episodes", "0", "--out", str(tmp_path)]) == 2
    )
    assert main(["replay", str(tmp_path / "missing.hdf5")]) == 2
    assert "missing.hdf5" in capsys.readouterr().err


def test_replay_rebuilds_the_loop_its_episode_says_it_was_recorded_with():
    """Rate, controller and gain from the episode's metadata; a recorded k_f of 0 stays 0
    (it read as "not said" and became the default gain); what is not said is the loop's
    default."""
    from gelloforce.app.commands.record import _recorded_loop
    from gelloforce.control.loop import LoopConfig

    said = {"rate_hz": 500.0, "record_hz": 25.0, "controller": "fp", "k_f": 0.0}
    assert _recorded_loop(said) == (25.0, "fp", 0.0)
    defaults = LoopConfig()
    assert _recorded_loop({}) == (defaults.rate_hz, defaults.controller, defaults.k_f)
