"""Field types for a feedback law's name and a gain, derived from the control registries.

The accepted names are read from ``control/feedback/registry.py`` when a request is
validated and when the OpenAPI schema is generated, never copied into a ``Literal``, so a
registered law appears in the API's validation and in its schema's ``enum`` with no
change here. The gain's documented bounds are ``K_F_LIMITS``'s; the loop and the study
check enforce them with messages that name the condition (``app/web/rig_limits.py``).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, Field
from pydantic.config import JsonDict

from gelloforce.control.feedback.gain_limits import DEFAULT_K_F, K_F_LIMITS
from gelloforce.control.feedback.registry import law_names, law_spec


def _registered(name: str) -> str:
    law_spec(name)  # ValueError naming the known laws; pydantic reports it as a 422
    return name


def _law_enum(schema: JsonDict) -> None:
    schema["enum"] = list(law_names())


FeedbackLawName = Annotated[str, AfterValidator(_registered), Field(json_schema_extra=_law_enum)]
"""A registered feedback law's name."""

#: A k_f as the API takes it: finite and >= 0 here; the range the rig allows is checked
#: against the rig (its status, or K_F_LIMITS) where the condition can be named.
Gain = Annotated[
    float,
    Field(
        ge=0,
        allow_inf_nan=False,
        json_schema_extra={"maximum": K_F_LIMITS.hard_max, "default": DEFAULT_K_F},
    ),
]

#: A k_f the operator sets directly: refused here beyond the hard maximum (the control
#: process checks again, with the passivity guard's stable maximum).
OperatorGain = Annotated[float, Field(ge=0, le=K_F_LIMITS.hard_max, allow_inf_nan=False)]
