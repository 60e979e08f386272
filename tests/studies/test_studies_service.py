"""Studies and participants on a real SQLite file: allocation, withdrawal, deletion."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from sqlalchemy import inspect, select, text

from gelloforce.studies.allocation import generate_table
from gelloforce.studies.answers import submit_feedback, submit_tlx
from gelloforce.studies.db import make_engine, session_factory
from gelloforce.studies.errors import NotFoundError, StudyValidationError
from gelloforce.studies.models import AllocationSlot, Participant
from gelloforce.studies.schemas import ConditionSpec, DemographicsSpec
from gelloforce.studies.service import (
    allocation_table,
    create_study,
    delete_participant,
    enroll_participant,
    get_participant,
    get_study,
    list_studies,
    withdraw,
)
from gelloforce.studies.sessions import (
    end_practice,
    end_trial,
    link_recording,
    record_outcome,
    start_practice,
    start_trial,
)
from gelloforce.studies.tlx import PAIRS
from gelloforce.studies.tokens import issue_tlx_token


@pytest.mark.parametrize("block_size", [2, 4])
def test_allocation_exactly_balanced_and_reproducible(session, make_spec, block_size):
    study = create_study(
        session, make_spec(f"s{block_size}", block_size=block_size, allocation_seed=987)
    )
    n_blocks = 6
    people = [enroll_participant(session, study, f"P{i:02d}") for i in range(block_size * n_blocks)]
    sequences = [p.sequence for p in people]
    for b in range(n_blocks):
        block = sequences[b * block_size : (b + 1) * block_size]
        assert block.count("AB") == block.count("BA") == block_size // 2
    # The stored table and the enrolments are exactly what the seed regenerates.
    assert sequences == generate_table(987, block_size, n_blocks)
    assert [s.sequence for s in allocation_table(session, study)] == sequences


def test_sequence_fixed_at_enrolment_survives_reopen(db_url, session, study):
    p = enroll_participant(session, study, "P01")
    sequence = p.sequence
    engine = make_engine(db_url)
    with session_factory(engine)() as other:
        again = get_participant(other, get_study(other, study.name), "P01")
        assert again.sequence == sequence
        assert [s.condition.key for s in again.sessions] == list(sequence)
    engine.dispose()


def test_withdrawn_slot_refilled_with_same_sequence(session, study):
    first = [enroll_participant(session, study, f"P{i}") for i in range(3)]
    withdraw(session, first[1])
    replacement = enroll_participant(session, study, "P1b")
    assert replacement.sequence == first[1].sequence
    assert replacement.slot_id == first[1].slot_id
    fourth = enroll_participant(session, study, "P3")
    # The block of four is still exactly balanced among the active participants.
    active = [first[0], replacement, first[2], fourth]
    assert sorted(p.sequence for p in active) == ["AB", "AB", "BA", "BA"]


def test_withdraw_without_refill_moves_on(session, study):
    p = enroll_participant(session, study, "P0")
    withdraw(session, p, refill=False)
    nxt = enroll_participant(session, study, "P1")
    assert nxt.slot_id != p.slot_id
    with pytest.raises(StudyValidationError, match="already withdrawn"):
        withdraw(session, p)


def test_duplicate_code_and_name_refused(session, study, make_spec):
    enroll_participant(session, study, "P01")
    with pytest.raises(StudyValidationError, match="already used"):
        enroll_participant(session, study, "P01")
    with pytest.raises(StudyValidationError, match="already exists"):
        create_study(session, make_spec())
    with pytest.raises(StudyValidationError, match="pseudonym"):
        enroll_participant(session, study, "jane.doe@example.org")
    assert session.scalar(select(Participant.code).where(Participant.code != "P01")) is None


def test_study_rules(make_spec):
    with pytest.raises(StudyValidationError, match="reveals the controller"):
        ConditionSpec("B", "Force feedback", "fp", 0.3)
    with pytest.raises(StudyValidationError, match="feedback law"):
        ConditionSpec("B", "Controller B", "magic", 0.3)
    with pytest.raises(StudyValidationError, match="k_f"):
        ConditionSpec("B", "Controller B", "fp", -1.0)
    with pytest.raises(StudyValidationError, match="even"):
        make_spec(block_size=3)
    with pytest.raises(StudyValidationError, match="tlx timing"):
        make_spec(tlx_timing="sometimes")
    with pytest.raises(StudyValidationError, match="age"):
        DemographicsSpec(age_years=7)
    assert make_spec().practice_duration_s == 120.0


def test_lookup_by_name_or_id(session, study):
    assert get_study(session, study.id) is study
    assert get_study(session, study.name) is study
    assert list_studies(session) == [study]
    with pytest.raises(NotFoundError):
        get_study(session, "nope")
    with pytest.raises(NotFoundError, match="no condition 'C'"):
        study.condition("C")


def _all_rows(session):
    """Every row of every table in the file, as text."""
    names = inspect(session.get_bind()).get_table_names()
    out = {}
    for name in names:
        out[name] = [
            " ".join(map(str, row)) for row in session.execute(text(f'SELECT * FROM "{name}"'))
        ]
    return out


def test_delete_participant_leaves_no_trace(db_path, session, study, ratings, tmp_path):
    keep = enroll_participant(session, study, "KEEP01", consent_at=datetime.now(UTC))
    code = "ZQXJ7WUNIQ"
    p = enroll_participant(
        session,
        study,
        code,
        consent_at=datetime.now(UTC),
        demographics=DemographicsSpec(
            age_years=34, gender="nonbinary-zq", robot_experience="little"
        ),
    )
    issue_tlx_token(session, p, "A")  # an unused token row that points at them
    episode = tmp_path / "episode_zq.hdf5"
    episode.write_bytes(b"data")
    for period in (1, 2):
        cond = p.session_for_period(period).condition
        start_practice(session, p, cond)
        end_practice(session, p, cond)
        start_trial(session, p, cond)
        end_trial(session, p, cond)
        record_outcome(session, p, cond, success=True, notes=f"notes about {code}")
        link_recording(session, p, cond, "episode", str(episode))
        submit_tlx(session, p, cond, ratings, {pair: pair[0] for pair in PAIRS})
    submit_feedback(session, p, f"feedback written by {code}")
    other_cond = keep.session_for_period(1).condition
    issue_tlx_token(session, keep, other_cond)
    pid = p.id
    before = _all_rows(session)
    assert any(code in row for rows in before.values() for row in rows)

    report = delete_participant(session, p, delete_files=True)
    assert report.files == (episode, episode)
    assert not episode.exists()

    session.expire_all()
    after = _all_rows(session)
    for table, rows in after.items():
        for row in rows:
            assert code not in row and "nonbinary-zq" not in row, (table, row)
    # No row refers to the deleted id through a participant foreign key either.
    for table in (
        "study_demographics",
        "study_sessions",
        "study_tlx_responses",
        "study_feedback",
        "study_tlx_tokens",
    ):
        n = session.scalar(
            text(f"SELECT count(*) FROM {table} WHERE participant_id = :i"), {"i": pid}
        )
        assert n == 0, table
    assert session.scalar(text("SELECT count(*) FROM study_recordings")) == 0
    # The other participant is untouched; the slot is anonymous and released.
    assert get_participant(session, study, "KEEP01").sequence == keep.sequence
    slot_status = session.scalar(
        select(AllocationSlot.status).where(AllocationSlot.id == p.slot_id)
    )
    assert slot_status == "released"
    assert session.scalar(text("SELECT count(*) FROM study_tlx_pairwise")) == 0
    # secure_delete + WAL checkpoint: the bytes are gone from the file too.
    session.close()
    for f in db_path.parent.glob(db_path.name + "*"):
        blob = f.read_bytes()
        assert code.encode() not in blob, f.name
        assert b"nonbinary-zq" not in blob, f.name


def test_two_conditions_that_run_the_same_controller_are_refused() -> None:
    """none k_f 0 against none k_f 0 was accepted (issue 30, item 4); a compensation
    difference alone is a real comparison."""
    from gelloforce.studies.schemas import ConditionSpec, StudySpec

    def spec(b: ConditionSpec) -> StudySpec:
        return StudySpec(
            "same", "door_opening", (ConditionSpec("A", "Controller A", "none", 0.0), b)
        )

    with pytest.raises(StudyValidationError, match="same controller"):
        spec(ConditionSpec("B", "Controller B", "none", 0.0))
    spec(ConditionSpec("B", "Controller B", "none", 0.0, compensation=True))


def test_any_law_at_kf_zero_is_none_for_the_same_controller_check() -> None:
    """fp at k_f 0 feeds no force back: against none it is the same controller, and so
    are two gain laws both at k_f 0. Compensation still tells them apart."""
    from gelloforce.studies.schemas import ConditionSpec, StudySpec

    def spec(a: ConditionSpec, b: ConditionSpec) -> StudySpec:
        return StudySpec("same", "door_opening", (a, b))

    none = ConditionSpec("A", "Controller A", "none", 0.0)
    for b in (
        ConditionSpec("B", "Controller B", "fp", 0.0),
        ConditionSpec("B", "Controller B", "fp_jacobian", 0.0),
    ):
        with pytest.raises(StudyValidationError, match=r"same controller \(no force feedback"):
            spec(none, b)
    with pytest.raises(StudyValidationError, match="same controller"):
        spec(
            ConditionSpec("A", "Controller A", "fp_jacobian", 0.0),
            ConditionSpec("B", "Controller B", "fp", 0.0),
        )
    # Real comparisons stay accepted.
    spec(none, ConditionSpec("B", "Controller B", "fp", 0.0, compensation=True))
    spec(none, ConditionSpec("B", "Controller B", "fp", 0.02))
    spec(
        ConditionSpec("A", "Controller A", "fp", 0.02),
        ConditionSpec("B", "Controller B", "fp_jacobian", 0.02),
    )
    with pytest.raises(StudyValidationError, match=r"same controller \(fp, k_f 0.02"):
        spec(
            ConditionSpec("A", "Controller A", "fp", 0.02),
            ConditionSpec("B", "Controller B", "fp", 0.02),
        )
