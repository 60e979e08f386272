"""Jinja2 templates from ``frontend/templates`` with the helpers every page needs."""

from __future__ import annotations

from pathlib import Path

from fastapi.templating import Jinja2Templates

from gelloforce.app.web.security.csrf import csrf_token
from gelloforce.control.feedback.registry import LAWS, LawSpec

FRONTEND_DIR = Path(__file__).resolve().parents[2] / "frontend"
TEMPLATES_DIR = FRONTEND_DIR / "templates"
STATIC_DIR = FRONTEND_DIR / "static"


def build_templates() -> Jinja2Templates:
    """Autoescaping is on for .html (Starlette's default), so user text is never markup."""
    templates = Jinja2Templates(directory=str(TEMPLATES_DIR))
    templates.env.globals["csrf_token"] = csrf_token
    # Read when a page renders: a registered law appears in every form that offers one.
    templates.env.globals["feedback_laws"] = _feedback_laws
    templates.env.globals["study_tasks"] = _study_tasks
    return templates


def _feedback_laws() -> list[LawSpec]:
    """The registered feedback laws (control/feedback/registry.py), in order."""
    return list(LAWS.values())


def _study_tasks() -> list[tuple[str, str]]:
    """(name, label) of the registered tasks (sim/tasks/__init__.py), for the study form."""
    from gelloforce.sim.tasks import TASKS

    out = []
    for name, factory in TASKS.items():
        kind = "sim" if getattr(factory, "simulated", False) else "real"
        out.append((name, f"{name.replace('_', ' ').capitalize()} ({kind})"))
    return out
