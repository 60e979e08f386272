"""The feedback laws by name: one descriptor per law, the only list of them there is.

Everything that offers a choice of law derives it from :data:`LAWS`: the loop's config
check, the CLI's ``--controller`` choices, the web API's schemas and validation, the
study and operator consoles' forms, and the studies library's condition check. Adding
a law is one :func:`register_law` call (``tests/app/test_law_registry.py``
adds one in a fixture and finds it in all of them).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from gelloforce.control.feedback.laws import (
    FeedbackLaw,
    ForcePositionFeedback,
    JacobianFn,
    JacobianForcePositionFeedback,
    NoFeedback,
)


@dataclass(frozen=True)
class LawInputs:
    """What the loop can give a law when it builds one."""

    k_f: float
    follower_jacobian: JacobianFn | None = None
    leader_jacobian: JacobianFn | None = None
    length_scale: float = 1.0


@dataclass(frozen=True)
class LawSpec:
    """One feedback law: its name, what it is, what it needs, how it is built."""

    name: str
    summary: str
    """One line for the CLI's help and the consoles."""
    has_gain: bool
    """Whether ``k_f`` means anything to it (``none`` feeds nothing back: its k_f is 0)."""
    needs_jacobians: bool
    build: Callable[[LawInputs], FeedbackLaw]

    def make(self, inputs: LawInputs) -> FeedbackLaw:
        """Build the law; a law that needs the arms' Jacobians refuses to run without."""
        if self.needs_jacobians and (
            inputs.follower_jacobian is None or inputs.leader_jacobian is None
        ):
            raise ValueError(f"{self.name} needs follower and leader Jacobians")
        return self.build(inputs)


def _jacobian_law(inputs: LawInputs) -> FeedbackLaw:
    assert inputs.follower_jacobian is not None and inputs.leader_jacobian is not None
    return JacobianForcePositionFeedback(
        follower_jacobian=inputs.follower_jacobian,
        leader_jacobian=inputs.leader_jacobian,
        k_f=inputs.k_f,
        length_scale=inputs.length_scale,
    )


#: Name -> law, in the order the consoles list them.
LAWS: dict[str, LawSpec] = {}


def register_law(spec: LawSpec) -> LawSpec:
    """Add a law (its name must be new); returns it."""
    if spec.name in LAWS:
        raise ValueError(f"a feedback law named {spec.name!r} is already registered")
    LAWS[spec.name] = spec
    return spec


def law_names() -> tuple[str, ...]:
    """The registered laws' names, in registration order (read at call time)."""
    return tuple(LAWS)


def law_spec(name: str) -> LawSpec:
    """The law named ``name``; an unknown name is refused listing the known ones."""
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(
            f"unknown feedback law {name!r}; choose one of {', '.join(law_names())}"
        ) from None


def laws_help() -> str:
    """``"none (…), fp (…), …"`` for a CLI's ``--controller`` help."""
    return "; ".join(f"{spec.name}: {spec.summary}" for spec in LAWS.values())


register_law(
    LawSpec(
        name="none",
        summary="the original GELLO, no force feedback",
        has_gain=False,
        needs_jacobians=False,
        build=lambda inputs: NoFeedback(),
    )
)
register_law(
    LawSpec(
        name="fp",
        summary="the paper's tau_l = -k_f tau_ext, joint by joint",
        has_gain=True,
        needs_jacobians=False,
        build=lambda inputs: ForcePositionFeedback(k_f=inputs.k_f),
    )
)
register_law(
    LawSpec(
        name="fp_jacobian",
        summary="the end-effector force through both arms' Jacobians",
        has_gain=True,
        needs_jacobians=True,
        build=_jacobian_law,
    )
)
