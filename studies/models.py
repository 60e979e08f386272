"""ORM models of the user study: study, conditions, allocation, participants, sessions, answers.

Personal data is split on purpose: demographics sit in their own table keyed by the
participant and are never joined into answers, exports or analysis; every row that
belongs to a person hangs off ``study_participants`` with ``ON DELETE CASCADE``, so
deleting the participant removes every trace in one statement.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    false,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import Mapped, mapped_column, relationship

from gelloforce.studies.db import Base
from gelloforce.studies.errors import NotFoundError
from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S
from gelloforce.studies.tlx import SUBSCALE_KEYS


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite stores them naive)."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(
                "naive datetime given; pass an aware datetime (e.g. datetime.now(UTC))"
            )
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


def utcnow() -> datetime:
    """The current time, timezone-aware UTC (what every timestamp column stores)."""
    return datetime.now(UTC)


_CASCADE = "all, delete-orphan"


class Study(Base):
    """A two-condition within-subject study (crossover, AB/BA)."""

    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    protocol: Mapped[str] = mapped_column(Text, default="")
    task: Mapped[str] = mapped_column(String(100))
    practice_duration_s: Mapped[float] = mapped_column(Float, default=DEFAULT_PRACTICE_DURATION_S)
    tlx_timing: Mapped[str] = mapped_column(String(20), default="per_condition")
    block_size: Mapped[int] = mapped_column(Integer, default=4)
    allocation_seed: Mapped[int] = mapped_column(BigInteger)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    conditions: Mapped[list[Condition]] = relationship(
        back_populates="study", cascade=_CASCADE, passive_deletes=True, order_by="Condition.key"
    )
    participants: Mapped[list[Participant]] = relationship(
        back_populates="study", cascade=_CASCADE, passive_deletes=True, order_by="Participant.id"
    )
    slots: Mapped[list[AllocationSlot]] = relationship(
        cascade=_CASCADE, passive_deletes=True, order_by="AllocationSlot.position"
    )

    def condition(self, key_or_label: str) -> Condition:
        """The condition with this key ("A") or blind label ("Controller A")."""
        for cond in self.conditions:
            if key_or_label in (cond.key, cond.blind_label):
                return cond
        names = ", ".join(f"{c.key} ({c.blind_label})" for c in self.conditions)
        raise NotFoundError(
            f"study {self.name!r} has no condition {key_or_label!r}; it has {names}"
        )


class Condition(Base):
    """One arm: a blind label for participants, the controller settings for the rig."""

    __tablename__ = "study_conditions"
    __table_args__ = (
        UniqueConstraint("study_id", "key"),
        UniqueConstraint("study_id", "blind_label"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    key: Mapped[str] = mapped_column(String(1))
    blind_label: Mapped[str] = mapped_column(String(100))
    feedback_law: Mapped[str] = mapped_column(String(50))
    k_f: Mapped[float] = mapped_column(Float)
    compensation: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())

    study: Mapped[Study] = relationship(back_populates="conditions")


class AllocationSlot(Base):
    """One row of the concealed allocation table: position ``k`` gets ``sequence``.

    The table is generated from the study's seed in whole blocks, before anyone sees
    it. ``status`` is "open" (never used), "taken" or "released" (its participant
    withdrew, the slot is refilled next with the same sequence). No column names the
    person, so deleting a participant leaves the slot anonymous.
    """

    __tablename__ = "study_allocation_slots"
    __table_args__ = (UniqueConstraint("study_id", "position"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    position: Mapped[int] = mapped_column(Integer)
    block_index: Mapped[int] = mapped_column(Integer)
    sequence: Mapped[str] = mapped_column(String(2))
    status: Mapped[str] = mapped_column(String(10), default="open")


class Participant(Base):
    """A pseudonymous participant; the sequence is fixed at enrolment."""

    __tablename__ = "study_participants"
    __table_args__ = (UniqueConstraint("study_id", "code"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    code: Mapped[str] = mapped_column(String(32))
    slot_id: Mapped[int | None] = mapped_column(
        ForeignKey("study_allocation_slots.id", ondelete="SET NULL")
    )
    sequence: Mapped[str] = mapped_column(String(2))
    enrolled_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    consent_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    withdrawn: Mapped[bool] = mapped_column(Boolean, default=False)
    withdrawn_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    study: Mapped[Study] = relationship(back_populates="participants")
    demographics: Mapped[Demographics | None] = relationship(cascade=_CASCADE, passive_deletes=True)
    sessions: Mapped[list[ConditionSession]] = relationship(
        cascade=_CASCADE, passive_deletes=True, order_by="ConditionSession.period"
    )
    tlx_responses: Mapped[list[TLXResponse]] = relationship(
        cascade=_CASCADE, passive_deletes=True, order_by="TLXResponse.id"
    )
    feedback: Mapped[Feedback | None] = relationship(cascade=_CASCADE, passive_deletes=True)

    def session_for_period(self, period: int) -> ConditionSession:
        """The condition session of period 1 or 2."""
        for s in self.sessions:
            if s.period == period:
                return s
        raise LookupError(f"participant {self.code} has no period {period}")


class Demographics(Base):
    """Demographics, kept apart from answers (never joined into analysis or exports)."""

    __tablename__ = "study_demographics"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("study_participants.id", ondelete="CASCADE"), primary_key=True
    )
    age_years: Mapped[int | None] = mapped_column(Integer)
    gender: Mapped[str | None] = mapped_column(String(50))
    robot_experience: Mapped[str | None] = mapped_column(String(20))
    teleoperation_experience: Mapped[str | None] = mapped_column(String(20))


class ConditionSession(Base):
    """What happened with one condition: its period, practice and trial times, outcome."""

    __tablename__ = "study_sessions"
    __table_args__ = (
        UniqueConstraint("participant_id", "period"),
        UniqueConstraint("participant_id", "condition_id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("study_participants.id", ondelete="CASCADE")
    )
    condition_id: Mapped[int] = mapped_column(ForeignKey("study_conditions.id", ondelete="CASCADE"))
    period: Mapped[int] = mapped_column(Integer)
    practice_started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    practice_ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    trial_started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    trial_ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    success: Mapped[bool | None] = mapped_column(Boolean)
    task_time_s: Mapped[float | None] = mapped_column(Float)
    notes: Mapped[str] = mapped_column(Text, default="")
    interrupted_reason: Mapped[str | None] = mapped_column(Text)
    """Set when a started practice or trial could not go on as allocated (e.g. the rig
    restarted and could not be put back on the condition's controller); cleared by a
    restart of that step."""

    condition: Mapped[Condition] = relationship()
    recordings: Mapped[list[Recording]] = relationship(
        cascade=_CASCADE, passive_deletes=True, order_by="Recording.id"
    )


class Recording(Base):
    """A link from a session to a recorded episode or telemetry file."""

    __tablename__ = "study_recordings"

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("study_sessions.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(20))
    path: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


def _rating_checks() -> tuple[CheckConstraint, ...]:
    # The database refuses what validation refuses, as a second line of defence.
    return tuple(
        CheckConstraint(f"{k} >= 0 AND {k} <= 100 AND {k} % 5 = 0", name=f"{k}_range")
        for k in SUBSCALE_KEYS
    )


class TLXResponse(Base):
    """One NASA-TLX submission: six ratings for one participant and condition."""

    __tablename__ = "study_tlx_responses"
    __table_args__ = (UniqueConstraint("participant_id", "condition_id"), *_rating_checks())

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("study_participants.id", ondelete="CASCADE")
    )
    condition_id: Mapped[int] = mapped_column(ForeignKey("study_conditions.id", ondelete="CASCADE"))
    submitted_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    mental: Mapped[int] = mapped_column(Integer)
    physical: Mapped[int] = mapped_column(Integer)
    temporal: Mapped[int] = mapped_column(Integer)
    performance: Mapped[int] = mapped_column(Integer)
    effort: Mapped[int] = mapped_column(Integer)
    frustration: Mapped[int] = mapped_column(Integer)
    raw_score: Mapped[float] = mapped_column(Float)

    condition: Mapped[Condition] = relationship()
    pairwise: Mapped[list[TLXPairwiseChoice]] = relationship(
        cascade=_CASCADE, passive_deletes=True, order_by="TLXPairwiseChoice.id"
    )

    def ratings(self) -> dict[str, int]:
        """The six ratings keyed by subscale."""
        return {k: getattr(self, k) for k in SUBSCALE_KEYS}

    def weighted_score(self) -> float | None:
        """Weighted TLX if the 15 pairwise choices were given, else None."""
        if not self.pairwise:
            return None
        from gelloforce.studies.tlx import weighted_tlx, weights_from_pairwise

        choices = {(c.first, c.second): c.chosen for c in self.pairwise}
        return weighted_tlx(self.ratings(), weights_from_pairwise(choices))


class TLXPairwiseChoice(Base):
    """One of the 15 pairwise comparisons that weight a TLX response (revision 0002)."""

    __tablename__ = "study_tlx_pairwise"
    __table_args__ = (UniqueConstraint("response_id", "first", "second"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    response_id: Mapped[int] = mapped_column(
        ForeignKey("study_tlx_responses.id", ondelete="CASCADE")
    )
    first: Mapped[str] = mapped_column(String(20))
    second: Mapped[str] = mapped_column(String(20))
    chosen: Mapped[str] = mapped_column(String(20))


class Feedback(Base):
    """Free-text feedback, one per participant (revision 0002)."""

    __tablename__ = "study_feedback"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("study_participants.id", ondelete="CASCADE"), primary_key=True
    )
    text: Mapped[str] = mapped_column(Text, default="")
    submitted_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class TLXToken(Base):
    """A one-time link for the participant's TLX form; only the SHA-256 of the token is kept."""

    __tablename__ = "study_tlx_tokens"

    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("study_participants.id", ondelete="CASCADE")
    )
    condition_id: Mapped[int] = mapped_column(ForeignKey("study_conditions.id", ondelete="CASCADE"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
    used_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    superseded_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    """When a newer link was issued for the same form ("New link"): this one then opens
    nothing, so a participant holding it is told before filling anything in."""
