"""Studies, participants and guided-session steps as the API shows them."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from gelloforce.app.web.schemas.feedback import FeedbackLawName, Gain
from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S
from gelloforce.studies.sessions import MAX_TASK_TIME_S

Experience = Literal["none", "little", "moderate", "extensive"]


class ConditionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    blind_label: str = Field(min_length=1, max_length=100)
    feedback_law: FeedbackLawName
    k_f: Gain
    compensation: bool = False
    """Leader compensation (gravity, friction, joint limits) on in this condition."""


class StudyCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    task: str = Field(min_length=1, max_length=100)
    protocol: str = Field(default="", max_length=20000)
    practice_duration_s: float = Field(
        default=DEFAULT_PRACTICE_DURATION_S, ge=0, le=3600, allow_inf_nan=False
    )
    tlx_timing: Literal["per_condition", "end"] = "per_condition"
    block_size: int = Field(default=4, ge=2, le=100)
    allocation_seed: int | None = Field(default=None, ge=0, lt=2**63)
    condition_a: ConditionCreate
    condition_b: ConditionCreate


class ConditionPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    key: str
    blind_label: str
    feedback_law: str
    k_f: float
    compensation: bool = False


class StudyPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    task: str
    protocol: str
    practice_duration_s: float
    tlx_timing: str
    block_size: int
    created_at: datetime
    conditions: list[ConditionPublic]


class DemographicsCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    age_years: int | None = Field(default=None, ge=16, le=120)
    gender: str | None = Field(default=None, max_length=50)
    robot_experience: Experience | None = None
    teleoperation_experience: Experience | None = None


class ParticipantCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str | None = Field(default=None, pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")
    """Pseudonymous code; omitted draws one."""
    consent: bool = False
    """Informed consent already given (else it is the first step of the session)."""
    demographics: DemographicsCreate = Field(default_factory=DemographicsCreate)


class StepPublic(BaseModel):
    kind: str
    period: int | None = None
    condition_label: str | None = None
    in_progress: bool = False
    remaining_s: float | None = None
    interrupted: str | None = None
    """Why a step in progress must be restarted (e.g. the rig restarted mid-trial)."""
    description: str


class ParticipantDeleted(BaseModel):
    """What deleting a participant removed."""

    code: str
    files: int
    """Episode and telemetry files that were linked to them."""
    files_deleted: bool


class ParticipantPublic(BaseModel):
    id: int
    study_id: int
    code: str
    enrolled_at: datetime
    consent_at: datetime | None
    withdrawn: bool
    next_step: StepPublic
    """The sequence and the controllers are never shown here (allocation concealment)."""


class SessionAction(BaseModel):
    model_config = ConfigDict(extra="forbid")

    success: bool | None = None
    notes: str = Field(default="", max_length=10000)
    task_time_s: float | None = Field(default=None, ge=0, le=MAX_TASK_TIME_S, allow_inf_nan=False)
    feedback: str = Field(default="", max_length=10000)
    restart: bool = False


class ActionPublic(BaseModel):
    message: str
    tlx_url: str | None = None
    next_step: StepPublic


class TLXSubmit(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mental: int = Field(ge=0, le=100, multiple_of=5)
    physical: int = Field(ge=0, le=100, multiple_of=5)
    temporal: int = Field(ge=0, le=100, multiple_of=5)
    performance: int = Field(ge=0, le=100, multiple_of=5)
    effort: int = Field(ge=0, le=100, multiple_of=5)
    frustration: int = Field(ge=0, le=100, multiple_of=5)
