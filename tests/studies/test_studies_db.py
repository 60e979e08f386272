"""Engine settings and Alembic migrations on real SQLite files."""

from __future__ import annotations

import sqlite3
from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text
from sqlalchemy.exc import StatementError

from gelloforce.studies.answers import submit_feedback, submit_tlx
from gelloforce.studies.db import (
    VERSION_TABLE,
    Base,
    current_revision,
    default_database_url,
    downgrade_database,
    make_engine,
    session_factory,
    upgrade_database,
)
from gelloforce.studies.errors import TokenError
from gelloforce.studies.service import get_participant, get_study
from gelloforce.studies.tlx import PAIRS
from gelloforce.studies.tokens import hash_token

HEAD = "0005"
PREVIOUS = "0001"


def test_engine_pragmas(tmp_path):
    url = f"sqlite:///{tmp_path / 'deep' / 'dir' / 'x.sqlite3'}"
    engine = make_engine(url)  # creates the parent directories
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() >= 10_000
        assert conn.exec_driver_sql("PRAGMA secure_delete").scalar() == 1
    engine.dispose()
    assert (tmp_path / "deep" / "dir").is_dir()


def test_in_memory_url_works():
    engine = make_engine("sqlite://")
    with engine.connect() as conn:
        assert conn.exec_driver_sql("SELECT 1").scalar() == 1
    engine.dispose()


def test_the_database_url_comes_from_the_settings_only(monkeypatch, tmp_path):
    """The library reads no environment: the app's settings do, for serve and the CLI."""
    from gelloforce.app.web.settings import Settings

    monkeypatch.delenv("GELLOFORCE_DATABASE_URL", raising=False)
    monkeypatch.setenv("GELLOFORCE_DATA_DIR", str(tmp_path))
    assert default_database_url() == "sqlite:///data/gelloforce.sqlite3"
    assert default_database_url(tmp_path) == f"sqlite:///{tmp_path}/gelloforce.sqlite3"
    assert Settings().database_url == f"sqlite:///{tmp_path}/gelloforce.sqlite3"
    monkeypatch.setenv("GELLOFORCE_DATABASE_URL", "sqlite:///elsewhere.db")
    assert Settings().database_url == "sqlite:///elsewhere.db"
    assert default_database_url() == "sqlite:///data/gelloforce.sqlite3"


def test_upgrade_from_empty_without_alembic_ini(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no alembic.ini here: the config is built in code
    url = f"sqlite:///{tmp_path / 'fresh.sqlite3'}"
    assert current_revision(url) is None
    upgrade_database(url)
    assert current_revision(url) == HEAD
    upgrade_database(url)  # idempotent
    engine = make_engine(url)
    names = set(inspect(engine).get_table_names())
    assert {
        "studies",
        "study_participants",
        "study_tlx_responses",
        "study_tlx_pairwise",
        VERSION_TABLE,
    } <= names
    assert "alembic_version" not in names  # the web app's version table is not ours
    # The models and the migrations describe the same schema.
    with engine.connect() as conn:
        ctx = MigrationContext.configure(
            conn, opts={"version_table": VERSION_TABLE, "compare_type": True}
        )
        assert compare_metadata(ctx, Base.metadata) == []
    engine.dispose()


def _insert_at_previous_revision(path):
    """Rows as version 0001 of the package would have written them (plain SQL, no ORM)."""
    con = sqlite3.connect(path)
    now = "2026-01-01 10:00:00.000000"
    with con:
        con.execute(
            "INSERT INTO studies VALUES (1, 'legacy', 'protocol v1', 'nut_assembly', 120.0, 'per_condition', 2, 99, ?)",
            (now,),
        )
        con.execute("INSERT INTO study_conditions VALUES (1, 1, 'A', 'Controller A', 'none', 0.0)")
        con.execute("INSERT INTO study_conditions VALUES (2, 1, 'B', 'Controller B', 'fp', 0.25)")
        con.execute("INSERT INTO study_allocation_slots VALUES (1, 1, 0, 0, 'BA', 'taken')")
        con.execute("INSERT INTO study_allocation_slots VALUES (2, 1, 1, 0, 'AB', 'open')")
        con.execute(
            "INSERT INTO study_participants VALUES (1, 1, 'OLD01', 1, 'BA', ?, ?, 0, NULL)",
            (now, now),
        )
        con.execute("INSERT INTO study_demographics VALUES (1, 29, 'm', 'little', 'none')")
        con.execute(
            "INSERT INTO study_sessions VALUES (1, 1, 2, 1, ?, ?, ?, ?, 1, 75.5, 'smooth')",
            (now, now, now, now),
        )
        con.execute(
            "INSERT INTO study_sessions VALUES (2, 1, 1, 2, NULL, NULL, NULL, NULL, NULL, NULL, '')"
        )
        con.execute(
            "INSERT INTO study_recordings VALUES (1, 1, 'episode', 'episodes/old01_p1.hdf5', ?)",
            (now,),
        )
        con.execute(
            "INSERT INTO study_tlx_responses VALUES (1, 1, 2, ?, 55, 40, 30, 20, 50, 25, 36.666666)",
            (now,),
        )
    con.close()


def _web_app_tables(path):
    """Tables another package (the web app) keeps in the same file, with its own versioning."""
    con = sqlite3.connect(path)
    with con:
        con.execute("CREATE TABLE users (id INTEGER PRIMARY KEY, name TEXT)")
        con.execute("INSERT INTO users VALUES (1, 'experimenter')")
        con.execute("CREATE TABLE alembic_version (version_num VARCHAR(32) PRIMARY KEY)")
        con.execute("INSERT INTO alembic_version VALUES ('webapp_0003')")
    con.close()


def _web_app_rows(path):
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT * FROM users").fetchall(), con.execute(
            "SELECT * FROM alembic_version"
        ).fetchall()
    finally:
        con.close()


def test_upgrade_from_previous_revision_keeps_data(tmp_path, ratings):
    path = tmp_path / "old.sqlite3"
    url = f"sqlite:///{path}"
    _web_app_tables(path)
    upgrade_database(url, PREVIOUS)
    assert current_revision(url) == PREVIOUS
    assert "study_feedback" not in inspect(make_engine(url)).get_table_names()
    _insert_at_previous_revision(path)

    upgrade_database(url)
    assert current_revision(url) == HEAD
    engine = make_engine(url)
    with session_factory(engine)() as session:
        study = get_study(session, "legacy")
        assert (study.protocol, study.block_size, study.allocation_seed) == ("protocol v1", 2, 99)
        assert study.condition("B").k_f == 0.25
        # Conditions from before 0004 ran without leader compensation.
        assert [c.compensation for c in study.conditions] == [False, False]
        p = get_participant(session, study, "OLD01")
        assert p.sequence == "BA" and p.consent_at == datetime(2026, 1, 1, 10, tzinfo=UTC)
        assert p.demographics.age_years == 29
        s1 = p.session_for_period(1)
        assert (s1.condition.key, s1.success, s1.task_time_s, s1.notes) == (
            "B",
            True,
            75.5,
            "smooth",
        )
        assert [r.path for r in s1.recordings] == ["episodes/old01_p1.hdf5"]
        [old] = p.tlx_responses
        assert old.ratings() == ratings and old.pairwise == [] and old.weighted_score() is None
        # The new revision's tables work with the old rows.
        submit_feedback(session, p, "fine")
        submit_tlx(session, p, "A", ratings, {pair: pair[1] for pair in PAIRS})
    engine.dispose()
    # The web app's tables and version row were left alone.
    assert _web_app_rows(path) == ([(1, "experimenter")], [("webapp_0003",)])


def test_downgrade_to_previous_keeps_old_tables(tmp_path):
    path = tmp_path / "down.sqlite3"
    url = f"sqlite:///{path}"
    _web_app_tables(path)
    upgrade_database(url, PREVIOUS)
    _insert_at_previous_revision(path)
    upgrade_database(url)
    downgrade_database(url, PREVIOUS)
    assert current_revision(url) == PREVIOUS
    engine = make_engine(url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT code FROM study_participants")).scalars().all() == [
            "OLD01"
        ]
        assert "study_tlx_tokens" not in inspect(conn).get_table_names()
    engine.dispose()
    downgrade_database(url, "base")
    assert current_revision(url) is None
    assert _web_app_rows(path) == ([(1, "experimenter")], [("webapp_0003",)])


@pytest.mark.parametrize("naive", [datetime(2026, 1, 1)])
def test_naive_datetimes_refused(session, study, naive):
    from gelloforce.studies.service import enroll_participant

    with pytest.raises(StatementError, match="naive datetime"):
        enroll_participant(session, study, "P01", consent_at=naive)


def test_downgrade_of_condition_compensation_keeps_the_sessions(tmp_path):
    """0004 -> 0003 drops the column in place: a rebuilt study_conditions table would take
    every session (and its recordings) with it through ON DELETE CASCADE."""
    path = tmp_path / "comp.sqlite3"
    url = f"sqlite:///{path}"
    _web_app_tables(path)
    upgrade_database(url, PREVIOUS)
    _insert_at_previous_revision(path)
    upgrade_database(url)
    downgrade_database(url, "0003")
    assert current_revision(url) == "0003"
    engine = make_engine(url)
    with engine.connect() as conn:
        columns = {c["name"] for c in inspect(conn).get_columns("study_conditions")}
        assert "compensation" not in columns
        assert conn.execute(text("SELECT count(*) FROM study_sessions")).scalar() == 2
        assert conn.execute(text("SELECT count(*) FROM study_recordings")).scalar() == 1
    engine.dispose()
    upgrade_database(url)
    assert current_revision(url) == HEAD


def test_downgrade_through_batch_mode_keeps_every_session_and_recording(tmp_path):
    """0003's downgrade rebuilds study_sessions (batch mode): with foreign keys on, the DROP
    of the old table deleted every recording through ON DELETE CASCADE. Migrations run with
    them off, and the foreign-key check afterwards finds nothing orphaned."""
    path = tmp_path / "batch.sqlite3"
    url = f"sqlite:///{path}"
    _web_app_tables(path)
    upgrade_database(url, PREVIOUS)
    _insert_at_previous_revision(path)
    upgrade_database(url)
    downgrade_database(url, "0002")
    engine = make_engine(url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM study_sessions")).scalar() == 2
        assert conn.execute(text("SELECT count(*) FROM study_recordings")).scalar() == 1
        # Connections enforce foreign keys as before (make_engine turns them on).
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
    engine.dispose()
    upgrade_database(url)
    assert current_revision(url) == HEAD


def test_a_link_issued_before_0005_still_opens_its_form_and_downgrade_keeps_it(tmp_path, make_spec):
    """0005 adds ``superseded_at``: a live link issued at 0004 is not superseded after
    the upgrade, a new one supersedes it, and going back to 0004 keeps every link."""
    from gelloforce.studies.service import create_study, enroll_participant
    from gelloforce.studies.tokens import issue_tlx_token, resolve_tlx_token

    url = f"sqlite:///{tmp_path / 'tokens.sqlite3'}"
    upgrade_database(url, "0004")
    engine = make_engine(url)
    with session_factory(engine)() as session:
        study = create_study(session, make_spec())
        participant = enroll_participant(session, study, "P01")
        participant_id, condition_id = participant.id, study.condition("A").id
    with engine.begin() as conn:  # a link as 0004's code wrote it
        conn.execute(
            text(
                "INSERT INTO study_tlx_tokens (token_hash, participant_id, condition_id, "
                "created_at, expires_at) VALUES (:h, :p, :c, :t, :e)"
            ),
            {
                "h": hash_token("old-link"),
                "p": participant_id,
                "c": condition_id,
                "t": datetime(2026, 12, 1),
                "e": datetime(2099, 1, 1),
            },
        )
    engine.dispose()
    upgrade_database(url)
    assert current_revision(url) == HEAD
    engine = make_engine(url)
    with session_factory(engine)() as session:
        participant = get_participant(session, get_study(session, make_spec().name), "P01")
        assert resolve_tlx_token(session, "old-link")[1].key == "A"
        issue_tlx_token(session, participant, "A")
        with pytest.raises(TokenError, match="replaced"):
            resolve_tlx_token(session, "old-link")
    engine.dispose()
    downgrade_database(url, "0004")
    with make_engine(url).connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM study_tlx_tokens")).scalar() == 2
        assert "superseded_at" not in {
            c["name"] for c in inspect(conn).get_columns("study_tlx_tokens")
        }
