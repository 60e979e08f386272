"""User studies of the force-feedback controller: database, allocation, NASA-TLX, analysis.

The public API is re-exported here lazily (PEP 562), so ``import studies`` — and with it
``gelloforce --help`` — does not import SQLAlchemy, scipy or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    # database
    "Base": "studies.db",
    "make_engine": "studies.db",
    "session_factory": "studies.db",
    "upgrade_database": "studies.db",
    "default_database_url": "studies.db",
    # errors
    "StudyError": "studies.errors",
    "NotFoundError": "studies.errors",
    "StudyValidationError": "studies.errors",
    "TLXValidationError": "studies.errors",
    "DuplicateSubmissionError": "studies.errors",
    "StepOrderError": "studies.errors",
    "TokenError": "studies.errors",
    # inputs
    "StudySpec": "studies.schemas",
    "ConditionSpec": "studies.schemas",
    "DemographicsSpec": "studies.schemas",
    "Step": "studies.schemas",
    "FEEDBACK_LAWS": "studies.schemas",
    # models
    "Study": "studies.models",
    "Condition": "studies.models",
    "Participant": "studies.models",
    "TLXResponse": "studies.models",
    # TLX definition
    "SUBSCALES": "studies.tlx",
    "PAIRS": "studies.tlx",
    # services
    "create_study": "studies.service",
    "list_studies": "studies.service",
    "get_study": "studies.service",
    "get_participant": "studies.service",
    "get_participant_by_id": "studies.service",
    "enroll_participant": "studies.service",
    "record_consent": "studies.service",
    "withdraw": "studies.service",
    "delete_participant": "studies.service",
    "next_step": "studies.sessions",
    "start_practice": "studies.sessions",
    "end_practice": "studies.sessions",
    "start_trial": "studies.sessions",
    "end_trial": "studies.sessions",
    "record_outcome": "studies.sessions",
    "link_recording": "studies.sessions",
    "interrupt_step": "studies.sessions",
    "steps_in_progress": "studies.sessions",
    "submit_tlx": "studies.answers",
    "submit_feedback": "studies.answers",
    "issue_tlx_token": "studies.tokens",
    "resolve_tlx_token": "studies.tokens",
    "redeem_tlx_token": "studies.tokens",
    "submit_tlx_with_token": "studies.tokens",
    "analyze": "studies.analysis",
    "AnalysisResult": "studies.analysis",
    "export_long_csv": "studies.export",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'studies' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
