"""Smoke tests of `gelloforce study ...` through app.cli.main on a real SQLite file."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from gelloforce.app.cli import main


@pytest.fixture
def db(tmp_path) -> list[str]:
    return ["--db", f"sqlite:///{tmp_path / 'cli.sqlite3'}"]


def _create(db) -> int:
    return main(
        [
            "study",
            "create",
            "door-fp",
            *db,
            "--task",
            "door_opening",
            "--condition",
            "Controller A=none:0",
            "--condition",
            "Controller B=fp:0.02",
            "--block-size",
            "2",
            "--seed",
            "5",
            "--protocol",
            "Open the door.",
        ]
    )


def test_full_cli_workflow(db, tmp_path, capsys):
    assert _create(db) == 0
    assert "allocation seed 5" in capsys.readouterr().out
    assert main(["study", "list", *db]) == 0
    assert "door-fp\tdoor_opening\tController A / Controller B\t0 active" in capsys.readouterr().out
    for i in range(4):
        assert (
            main(
                [
                    "study",
                    "enroll",
                    "door-fp",
                    *db,
                    "--code",
                    f"P{i}",
                    "--consent",
                    "--age",
                    "30",
                    "--robot-experience",
                    "little",
                ]
            )
            == 0
        )
        assert f"enrolled P{i}" in capsys.readouterr().out
        for label, base in (("Controller A", 50), ("Controller B", 30)):
            args = [
                f"--{k}={base + 5 * i}"
                for k in ("mental", "physical", "temporal", "performance", "effort", "frustration")
            ]
            assert (
                main(["study", "record-tlx", "door-fp", f"P{i}", *db, "--condition", label, *args])
                == 0
            )
    out_dir = tmp_path / "results"
    assert main(["study", "analyze", "door-fp", *db, "--out", str(out_dir)]) == 0
    assert "| Mental Demand |" in capsys.readouterr().out
    assert {p.name for p in out_dir.iterdir()} == {"analysis.md", "analysis.csv", "tlx_boxplot.png"}
    long_csv = tmp_path / "long.csv"
    assert main(["study", "export", "door-fp", str(long_csv), *db]) == 0
    assert len(list(csv.DictReader(long_csv.open()))) == 4 * 2 * 6
    assert main(["study", "withdraw", "door-fp", "P3", *db]) == 0
    assert "refilled" in capsys.readouterr().out
    assert main(["study", "delete-participant", "door-fp", "P2", *db]) == 2
    assert "add --yes" in capsys.readouterr().err
    assert main(["study", "delete-participant", "door-fp", "P2", *db, "--yes"]) == 0
    assert "deleted P2" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("37", "37 is not a multiple of 5"),
        ("-5", "outside 0-100"),
        ("105", "outside 0-100"),
        (None, "missing subscale"),
    ],
)
def test_record_tlx_refusals(db, capsys, value, message):
    assert _create(db) == 0
    assert main(["study", "enroll", "door-fp", *db, "--code", "P0"]) == 0
    args = [f"--{k}=50" for k in ("mental", "physical", "temporal", "performance", "effort")]
    if value is not None:
        args.append(f"--frustration={value}")
    capsys.readouterr()
    assert main(["study", "record-tlx", "door-fp", "P0", *db, "--condition", "A", *args]) == 2
    assert message in capsys.readouterr().err


def test_user_errors_are_clear(db, capsys):
    assert main(["study", "enroll", "nope", *db]) == 2
    assert "no study 'nope'" in capsys.readouterr().err
    assert (
        main(["study", "create", "x", *db, "--task", "t", "--condition", "Controller A=none:0"])
        == 2
    )
    assert "exactly twice" in capsys.readouterr().err
    assert (
        main(
            [
                "study",
                "create",
                "x",
                *db,
                "--task",
                "t",
                "--condition",
                "A=warp:1",
                "--condition",
                "B=fp:1",
            ]
        )
        == 2
    )
    assert "feedback law 'warp'" in capsys.readouterr().err
    # A k_f the rig's loop would refuse at the session never makes it into a study.
    too_strong = ["--condition", "A=none:0", "--condition", "B=fp:0.3"]
    assert main(["study", "create", "x", *db, "--task", "t", *too_strong]) == 2
    assert "k_f 0.3 is outside the range the rig allows, [0, 0.1]" in capsys.readouterr().err
    assert main(["study", "list", *db]) == 0
    assert "x" not in capsys.readouterr().out.split()
    assert main(["study", "list", "--db", "not a url"]) == 2
    assert "cannot use database 'not a url'" in capsys.readouterr().err


def test_help_has_examples_and_stays_light(capsys):
    with pytest.raises(SystemExit):
        main(["study", "record-tlx", "--help"])
    out = capsys.readouterr().out
    assert "example:" in out and "How mentally demanding was the task?" in out
    # Registering the verb must not pull in SQLAlchemy, scipy or matplotlib.
    code = (
        "import argparse, sys; import gelloforce.app.commands.study as c; "
        "c.register(argparse.ArgumentParser().add_subparsers()); "
        "print(sorted(m for m in ('sqlalchemy', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    root = Path(__file__).resolve().parents[3]
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    )
    assert done.stdout.strip() == "[]"


def test_practice_in_seconds_and_one_spelling_of_per_condition(db, capsys):
    """The CLI speaks the web form's units and names (issue 11); old spellings still work."""
    from gelloforce.studies.db import make_engine, session_factory
    from gelloforce.studies.service import get_study

    base = [
        "--task",
        "t",
        "--condition",
        "Controller A=none:0",
        "--condition",
        "Controller B=fp:0.02",
    ]
    assert main(["study", "create", "s1", *db, *base, "--practice-s", "90"]) == 0
    assert main(["study", "create", "s2", *db, *base, "--practice-min", "1.5",
                 "--tlx-timing", "per-condition"]) == 0  # fmt: skip
    assert main(["study", "create", "s3", *db, *base, "--tlx-timing", "end"]) == 0
    engine = make_engine(db[1])
    with session_factory(engine)() as session:
        s1, s2, s3 = (get_study(session, name) for name in ("s1", "s2", "s3"))
        assert s1.practice_duration_s == s2.practice_duration_s == 90.0
        assert s3.practice_duration_s == 120.0
        assert s1.tlx_timing == s2.tlx_timing == "per_condition" and s3.tlx_timing == "end"
    engine.dispose()


def test_a_condition_can_switch_leader_compensation_on(db, capsys):
    """``LABEL=LAW:K_F:comp`` (issue 17): two conditions may differ only in compensation."""
    from gelloforce.studies.db import make_engine, session_factory
    from gelloforce.studies.service import get_study

    conditions = ["--condition", "Controller A=fp:0.02", "--condition", "Controller B=fp:0.02:comp"]
    assert main(["study", "create", "comp", *db, "--task", "t", *conditions]) == 0
    out = capsys.readouterr().out
    assert "B: Controller B -> fp, k_f = 0.02, leader compensation" in out
    assert "A: Controller A -> fp, k_f = 0.02\n" in out
    engine = make_engine(db[1])
    with session_factory(engine)() as session:
        by_key = {c.key: c.compensation for c in get_study(session, "comp").conditions}
    engine.dispose()
    assert by_key == {"A": False, "B": True}
    bad = ["--condition", "Controller A=fp:0.02", "--condition", "Controller B=fp:0.02:gravity"]
    assert main(["study", "create", "bad", *db, "--task", "t", *bad]) == 2
    assert "LABEL=LAW:K_F:comp" in capsys.readouterr().err
