"""One truth for the feedback laws: a law registered in a fixture, and nowhere else, is
offered by the CLI, accepted and listed by the API, shown in both consoles' forms, run by
the loop and accepted in a study condition (control/feedback/registry.py)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from gelloforce.control.feedback.gain_limits import K_F_LIMITS, KfLimits
from gelloforce.control.feedback.laws import ForcePositionFeedback
from gelloforce.control.feedback.registry import LAWS, LawInputs, LawSpec, register_law
from tests.app.conftest import study_body

NEW = "fp_half"


@pytest.fixture
def new_law() -> Iterator[LawSpec]:
    spec = register_law(
        LawSpec(
            name=NEW,
            summary="half of fp's torque, for this test",
            has_gain=True,
            needs_jacobians=False,
            build=lambda inputs: ForcePositionFeedback(k_f=inputs.k_f / 2, name=NEW),
        )
    )
    try:
        yield spec
    finally:
        del LAWS[NEW]


def _subcommand(parser, name):
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[name]


def test_the_cli_offers_it(new_law) -> None:
    from gelloforce.app.cli import build_parser

    parser = build_parser()
    for command in ("control", "record"):
        controller = next(
            a for a in _subcommand(parser, command)._actions if a.dest == "controller"
        )
        assert NEW in controller.choices and "half of fp" in controller.help
    args = parser.parse_args(["control", "--sim", "--controller", NEW])
    assert args.controller == NEW


def test_the_api_schema_and_validation_take_it(new_law, authed: TestClient) -> None:
    schema = authed.get("/openapi.json").json()["components"]["schemas"]
    assert NEW in schema["ConditionCreate"]["properties"]["feedback_law"]["enum"]
    assert NEW in schema["ControllerSet"]["properties"]["controller"]["enum"]
    body = study_body(condition_b={"blind_label": "Controller B", "feedback_law": NEW, "k_f": 0.01})
    created = authed.post("/api/studies", json=body)
    assert created.status_code == 201, created.text
    refused = authed.post(
        "/api/studies",
        json=study_body(
            name="other",
            condition_b={"blind_label": "Controller B", "feedback_law": "bilateral", "k_f": 0.01},
        ),
    )
    assert refused.status_code == 422 and "choose one of" in refused.text and NEW in refused.text


def test_both_consoles_offer_it(new_law, authed: TestClient) -> None:
    for page in ("/studies", "/operator"):
        html = authed.get(page).text
        assert f'<option value="{NEW}"' in html, page


def test_the_loop_runs_it(new_law) -> None:
    from gelloforce.control.loop import LoopConfig, TeleopLoop
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    law = new_law.make(LawInputs(k_f=0.01))
    assert np.allclose(law.leader_torque(np.ones(7), np.zeros(7), np.zeros(7)), -0.005)
    rig = build_sim_rig(SimRigConfig(task=None))
    try:
        loop = TeleopLoop.for_rig(rig, LoopConfig(controller=NEW, k_f=0.01))
        assert loop.law.name == NEW
        loop.set_controller("fp")
        loop.set_controller(NEW)
        loop.set_kf(0.02)
        assert loop.law.k_f == 0.01  # built by the law's own descriptor: half the gain
        for _ in range(5):
            loop.tick()
    finally:
        rig.close()


def test_one_set_of_gain_limits_and_one_wording() -> None:
    from gelloforce.app.web.rig_limits import default_limits
    from gelloforce.control.loop import LoopConfig
    from gelloforce.studies.errors import StudyValidationError

    assert LoopConfig().k_f_limits == K_F_LIMITS
    limits = default_limits()
    assert (limits.k_f_max, limits.k_f_safe_max) == (K_F_LIMITS.hard_max, K_F_LIMITS.stable_max)
    loop_reason = K_F_LIMITS.problem(1e9, passivity_guard=True)
    with pytest.raises(StudyValidationError) as refused:
        limits.check("B", "fp", 1e9)
    assert str(refused.value).startswith(f"condition B: {loop_reason}")
    with pytest.raises(ValueError, match="stable_max"):
        KfLimits(stable_max=0.5, hard_max=0.1)


def test_the_study_form_lists_the_registered_tasks(authed: TestClient) -> None:
    """From sim/tasks (all four simulated now), not a tuple in the template that still
    called the drawer and the whiteboard real."""
    from gelloforce.sim.tasks import TASKS

    html = authed.get("/studies").text
    for name in TASKS:
        assert f'<option value="{name}"' in html
    assert "(real)" not in html
