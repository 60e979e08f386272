"""User studies of the force-feedback controller: database, allocation, NASA-TLX, analysis.

The public API is re-exported here lazily (PEP 562), so ``import studies`` — and with it
``gelloforce --help`` — does not import SQLAlchemy, scipy or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the same names, eagerly, for the type checker (tests/test_exports.py)
    from gelloforce.studies.analysis import AnalysisResult as AnalysisResult
    from gelloforce.studies.analysis import analyze as analyze
    from gelloforce.studies.answers import submit_feedback as submit_feedback
    from gelloforce.studies.answers import submit_tlx as submit_tlx
    from gelloforce.studies.db import Base as Base
    from gelloforce.studies.db import default_database_url as default_database_url
    from gelloforce.studies.db import make_engine as make_engine
    from gelloforce.studies.db import session_factory as session_factory
    from gelloforce.studies.db import upgrade_database as upgrade_database
    from gelloforce.studies.errors import DuplicateSubmissionError as DuplicateSubmissionError
    from gelloforce.studies.errors import NotFoundError as NotFoundError
    from gelloforce.studies.errors import StepOrderError as StepOrderError
    from gelloforce.studies.errors import StudyError as StudyError
    from gelloforce.studies.errors import StudyValidationError as StudyValidationError
    from gelloforce.studies.errors import TLXValidationError as TLXValidationError
    from gelloforce.studies.errors import TokenError as TokenError
    from gelloforce.studies.export import export_long_csv as export_long_csv
    from gelloforce.studies.models import Condition as Condition
    from gelloforce.studies.models import Participant as Participant
    from gelloforce.studies.models import Study as Study
    from gelloforce.studies.models import TLXResponse as TLXResponse
    from gelloforce.studies.schemas import ConditionSpec as ConditionSpec
    from gelloforce.studies.schemas import DemographicsSpec as DemographicsSpec
    from gelloforce.studies.schemas import Step as Step
    from gelloforce.studies.schemas import StudySpec as StudySpec
    from gelloforce.studies.service import create_study as create_study
    from gelloforce.studies.service import delete_participant as delete_participant
    from gelloforce.studies.service import enroll_participant as enroll_participant
    from gelloforce.studies.service import get_participant as get_participant
    from gelloforce.studies.service import get_participant_by_id as get_participant_by_id
    from gelloforce.studies.service import get_study as get_study
    from gelloforce.studies.service import list_studies as list_studies
    from gelloforce.studies.service import record_consent as record_consent
    from gelloforce.studies.service import withdraw as withdraw
    from gelloforce.studies.sessions import end_practice as end_practice
    from gelloforce.studies.sessions import end_trial as end_trial
    from gelloforce.studies.sessions import interrupt_step as interrupt_step
    from gelloforce.studies.sessions import link_recording as link_recording
    from gelloforce.studies.sessions import next_step as next_step
    from gelloforce.studies.sessions import record_outcome as record_outcome
    from gelloforce.studies.sessions import start_practice as start_practice
    from gelloforce.studies.sessions import start_trial as start_trial
    from gelloforce.studies.sessions import steps_in_progress as steps_in_progress
    from gelloforce.studies.tlx import PAIRS as PAIRS
    from gelloforce.studies.tlx import SUBSCALES as SUBSCALES
    from gelloforce.studies.tokens import issue_tlx_token as issue_tlx_token
    from gelloforce.studies.tokens import redeem_tlx_token as redeem_tlx_token
    from gelloforce.studies.tokens import resolve_tlx_token as resolve_tlx_token
    from gelloforce.studies.tokens import submit_tlx_with_token as submit_tlx_with_token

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
