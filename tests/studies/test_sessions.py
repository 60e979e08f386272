"""The guided session: step order, practice timer, resuming after an interruption."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from gelloforce.studies.answers import submit_feedback, submit_tlx
from gelloforce.studies.db import make_engine, session_factory
from gelloforce.studies.errors import StepOrderError, StudyValidationError
from gelloforce.studies.service import (
    create_study,
    enroll_participant,
    get_participant,
    get_study,
    record_consent,
)
from gelloforce.studies.sessions import (
    end_practice,
    end_trial,
    interrupt_step,
    link_recording,
    next_step,
    record_outcome,
    start_practice,
    start_trial,
    steps_in_progress,
)

T0 = datetime(2026, 3, 1, 9, 0, tzinfo=UTC)


def _kinds(step):
    return (step.kind, step.period, step.condition_label, step.in_progress)


def _run_period(session, p, period, t):
    cond = p.session_for_period(period).condition
    start_practice(session, p, cond, at=t)
    end_practice(session, p, cond, at=t + timedelta(minutes=2))
    start_trial(session, p, cond, at=t + timedelta(minutes=3))
    end_trial(session, p, cond, at=t + timedelta(minutes=4, seconds=30))
    record_outcome(session, p, cond, success=True, notes="ok")
    return cond


def test_full_guided_order_per_condition(session, study, ratings):
    p = enroll_participant(session, study, "P01")
    first, second = (study.condition(k).blind_label for k in p.sequence)
    assert next_step(p).kind == "consent"
    record_consent(session, p, at=T0)
    assert _kinds(next_step(p, now=T0)) == ("practice", 1, first, False)
    cond = _run_period(session, p, 1, T0)
    assert p.session_for_period(1).task_time_s == 90.0
    assert _kinds(next_step(p)) == ("tlx", 1, first, False)
    with pytest.raises(StepOrderError, match="next step is tlx, period 1"):
        start_practice(session, p, p.session_for_period(2).condition)
    submit_tlx(session, p, cond, ratings)
    assert _kinds(next_step(p)) == ("practice", 2, second, False)
    cond2 = _run_period(session, p, 2, T0 + timedelta(minutes=10))
    assert _kinds(next_step(p)) == ("tlx", 2, second, False)
    submit_tlx(session, p, cond2, ratings)
    assert next_step(p).kind == "feedback"
    submit_feedback(session, p, "")
    assert next_step(p).kind == "done"


def test_tlx_at_end(session, make_spec, ratings):
    study = create_study(session, make_spec("end", tlx_timing="end"))
    p = enroll_participant(session, study, "P01", consent_at=T0)
    c1 = _run_period(session, p, 1, T0)
    assert next_step(p).kind == "practice" and next_step(p).period == 2
    c2 = _run_period(session, p, 2, T0)
    assert _kinds(next_step(p))[:2] == ("tlx", 1)
    submit_tlx(session, p, c1, ratings)
    assert _kinds(next_step(p))[:2] == ("tlx", 2)
    submit_tlx(session, p, c2, ratings)
    assert next_step(p).kind == "feedback"


def test_interrupted_session_resumes_where_it_stopped(db_url, session, study):
    p = enroll_participant(session, study, "P01", consent_at=T0)
    cond = p.session_for_period(1).condition
    start_practice(session, p, cond, at=T0)
    session.close()  # the web process dies mid-practice

    engine = make_engine(db_url)
    with session_factory(engine)() as fresh:
        again = get_participant(fresh, get_study(fresh, study.name), "P01")
        step = next_step(again, now=T0 + timedelta(seconds=45))
        assert _kinds(step) == ("practice", 1, cond.blind_label, True)
        assert step.remaining_s == pytest.approx(75.0)
        assert next_step(again, now=T0 + timedelta(minutes=5)).remaining_s == 0.0
        end_practice(fresh, again, cond.key, at=T0 + timedelta(minutes=2))
        start_trial(fresh, again, cond.key, at=T0 + timedelta(minutes=3))
    engine.dispose()

    engine = make_engine(db_url)
    with session_factory(engine)() as fresh:
        again = get_participant(fresh, get_study(fresh, study.name), "P01")
        assert _kinds(next_step(again)) == ("trial", 1, cond.blind_label, True)
        # The experimenter may restart an interrupted trial from zero, but not a finished one.
        start_trial(fresh, again, cond.key, at=T0 + timedelta(minutes=6), restart=True)
        end_trial(fresh, again, cond.key, at=T0 + timedelta(minutes=7))
        assert again.session_for_period(1).task_time_s == 60.0
        with pytest.raises(StepOrderError):
            start_trial(fresh, again, cond.key, restart=True)
        assert next_step(again).kind == "outcome"
    engine.dispose()


def test_interrupted_step_must_be_restarted(session, study):
    """A step marked interrupted (rig lost its controller) cannot be ended, only restarted."""
    p = enroll_participant(session, study, "P01", consent_at=T0)
    other = enroll_participant(session, study, "P02", consent_at=T0)
    cond = p.session_for_period(1).condition
    assert interrupt_step(session, p, "nothing running") is None
    start_practice(session, p, cond, at=T0)
    end_practice(session, p, cond, at=T0 + timedelta(minutes=2))
    start_trial(session, p, cond, at=T0 + timedelta(minutes=3))
    assert [(q.code, s.kind) for q, s in steps_in_progress(session)] == [("P01", "trial")]

    step = interrupt_step(session, p, "the web server restarted")
    assert step.interrupted == "the web server restarted" and step.in_progress
    assert step.describe().endswith("(interrupted)")
    assert steps_in_progress(session) == []  # nothing left to re-apply
    with pytest.raises(StepOrderError, match="interrupted.*restart it"):
        end_trial(session, p, cond, at=T0 + timedelta(minutes=4))
    start_trial(session, p, cond, at=T0 + timedelta(minutes=5), restart=True)
    assert next_step(p).interrupted is None
    end_trial(session, p, cond, at=T0 + timedelta(minutes=6))
    assert next_step(p).kind == "outcome" and next_step(other).kind == "practice"


def test_out_of_order_and_bad_values(session, study):
    p = enroll_participant(session, study, "P01")
    cond = p.session_for_period(1).condition
    with pytest.raises(StepOrderError, match="next step is consent"):
        start_practice(session, p, cond)
    record_consent(session, p, at=T0)
    with pytest.raises(StepOrderError, match="cannot start trial"):
        start_trial(session, p, cond)
    with pytest.raises(StepOrderError, match="trial has not ended"):
        record_outcome(session, p, cond, success=True)
    start_practice(session, p, cond, at=T0)
    with pytest.raises(StudyValidationError, match="before its start"):
        end_practice(session, p, cond, at=T0 - timedelta(seconds=1))
    with pytest.raises(StudyValidationError, match="recording kind"):
        link_recording(session, p, cond, "video", "x.mp4")
    rec = link_recording(session, p, cond, "telemetry", "runs/p01/telemetry.jsonl")
    assert p.session_for_period(1).recordings == [rec]


def test_a_task_time_beyond_a_day_is_refused_and_the_outcome_kept(session, study):
    """1e308 s used to be stored (issue 30, item 2)."""
    p = enroll_participant(session, study, "P01")
    record_consent(session, p, at=T0)
    cond = _run_period(session, p, 1, T0)
    for bad in (1e308, 86401.0, -1.0, float("nan")):
        with pytest.raises(StudyValidationError, match="between 0 and 86400 s"):
            record_outcome(session, p, cond, success=False, task_time_s=bad)
    s = p.session_for_period(1)
    assert s.success is True and s.task_time_s == pytest.approx(90.0)
