"""Operator commands to the control process."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from gelloforce.app.web.schemas.feedback import FeedbackLawName, OperatorGain


class ControllerSet(BaseModel):
    model_config = ConfigDict(extra="forbid")

    controller: FeedbackLawName


class GainSet(BaseModel):
    model_config = ConfigDict(extra="forbid")

    k_f: OperatorGain
    """Checked by the control process against its limits (control/feedback/gain_limits.py)."""


class TaskReset(BaseModel):
    model_config = ConfigDict(extra="forbid")

    seed: int | None = Field(default=None, ge=0, lt=2**31)


class EpisodeStop(BaseModel):
    model_config = ConfigDict(extra="forbid")

    success: bool | None = None


class EpisodeStart(BaseModel):
    model_config = ConfigDict(extra="forbid")

    note: str = Field(default="", max_length=1000)


class ControlReply(BaseModel):
    ok: bool = True
    reply: dict[str, object] = Field(default_factory=dict)


class Health(BaseModel):
    state: str
    description: str
    pid: int | None
    restarts: int
    last_exit_code: int | None
    last_error: str | None
    status_age_s: float | None
    status: dict[str, object] | None
    events: list[dict[str, object]]
    telemetry_clients: int
    telemetry_received: int
    degraded: list[str] = []
    """What works less than it should while the rig runs: control.log that cannot be
    written, a control process that stopped answering, a loop below its rate
    (app/web/supervisor.py)."""
    slow_loop: str | None = None
    """The loop's rate in words while it ticks more than 5 % below its rate."""
