"""User studies of the force-feedback controller: database, allocation, NASA-TLX, analysis.

The public API is re-exported here lazily (PEP 562), so ``import studies`` — and with it
``gelloforce --help`` — does not import SQLAlchemy, scipy or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    # database
    "Base": "gelloforce.studies.db",
    "make_engine": "gelloforce.studies.db",
    "session_factory": "gelloforce.studies.db",
    "upgrade_database": "gelloforce.studies.db",
    "default_database_url": "gelloforce.studies.db",
    # errors
    "StudyError": "gelloforce.studies.errors",
    "NotFoundError": "gelloforce.studies.errors",
    "StudyValidationError": "gelloforce.studies.errors",
    "TLXValidationError": "gelloforce.studies.errors",
    "DuplicateSubmissionError": "gelloforce.studies.errors",
    "StepOrderError": "gelloforce.studies.errors",
    "TokenError": "gelloforce.studies.errors",
    # inputs
    "StudySpec": "gelloforce.studies.schemas",
    "ConditionSpec": "gelloforce.studies.schemas",
    "DemographicsSpec": "gelloforce.studies.schemas",
    "Step": "gelloforce.studies.schemas",
    # models
    "Study": "gelloforce.studies.models",
    "Condition": "gelloforce.studies.models",
    "Participant": "gelloforce.studies.models",
    "TLXResponse": "gelloforce.studies.models",
    # TLX definition
    "SUBSCALES": "gelloforce.studies.tlx",
    "PAIRS": "gelloforce.studies.tlx",
    # services
    "create_study": "gelloforce.studies.service",
    "list_studies": "gelloforce.studies.service",
    "get_study": "gelloforce.studies.service",
    "get_participant": "gelloforce.studies.service",
    "get_participant_by_id": "gelloforce.studies.service",
    "enroll_participant": "gelloforce.studies.service",
    "record_consent": "gelloforce.studies.service",
    "withdraw": "gelloforce.studies.service",
    "delete_participant": "gelloforce.studies.service",
    "next_step": "gelloforce.studies.sessions",
    "start_practice": "gelloforce.studies.sessions",
    "end_practice": "gelloforce.studies.sessions",
    "start_trial": "gelloforce.studies.sessions",
    "end_trial": "gelloforce.studies.sessions",
    "record_outcome": "gelloforce.studies.sessions",
    "link_recording": "gelloforce.studies.sessions",
    "interrupt_step": "gelloforce.studies.sessions",
    "steps_in_progress": "gelloforce.studies.sessions",
    "submit_tlx": "gelloforce.studies.answers",
    "submit_feedback": "gelloforce.studies.answers",
    "issue_tlx_token": "gelloforce.studies.tokens",
    "resolve_tlx_token": "gelloforce.studies.tokens",
    "redeem_tlx_token": "gelloforce.studies.tokens",
    "submit_tlx_with_token": "gelloforce.studies.tokens",
    "analyze": "gelloforce.studies.analysis",
    "AnalysisResult": "gelloforce.studies.analysis",
    "export_long_csv": "gelloforce.studies.export",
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
