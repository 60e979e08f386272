"""Everything the lifespan hook builds, hung on ``app.state.gf`` for the routes to use."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from gelloforce.app.web.jobs import JobRunner
from gelloforce.app.web.security.sessions import LoginThrottle
from gelloforce.app.web.settings import Settings
from gelloforce.app.web.supervisor import ControlSupervisor
from gelloforce.app.web.telemetry import TelemetryHub
from gelloforce.app.web.tlx_links import TlxLinkStore

if TYPE_CHECKING:
    from gelloforce.app.web.viewer import Viewer


@dataclass
class AppState:
    """The web process's long-lived objects (one per app instance, none at import)."""

    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    jobs: JobRunner
    rig: ControlSupervisor
    hub: TelemetryHub
    viewer: Viewer | None = None
    rig_log: list[dict[str, object]] = field(default_factory=list)
    """Controller switches made for study sessions, with their outcome ("rig offline", ...)."""
    login_throttle: LoginThrottle = field(default_factory=LoginThrottle)
    tlx_links: TlxLinkStore = field(default_factory=TlxLinkStore)
    """Live participant links by TLX step, for the session page (not in the cookie)."""
    """Failed logins per user and per address (``app/web/security/sessions.py``)."""
