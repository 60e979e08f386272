"""The app factory: ``create_app(settings)`` wires routes now and builds engines/servers in the lifespan."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import shlex
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from starlette.middleware.sessions import SessionMiddleware

from gelloforce.app.web.settings import Settings

if TYPE_CHECKING:
    from gelloforce.app.web.state import AppState
    from gelloforce.control.ipc import ControlClient, TelemetrySubscriber

log = logging.getLogger(__name__)

SESSION_COOKIE = "gelloforce_session"
JOB_TICK_S = 0.5


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the FastAPI app; nothing connects or starts until the lifespan runs."""
    from gelloforce.app.web.api_docs import install_api_docs
    from gelloforce.app.web.body_limit import BodySizeLimit
    from gelloforce.app.web.errors import install_error_handlers
    from gelloforce.app.web.json_guard import NonFiniteJsonGuard
    from gelloforce.app.web.routes.api import auth, control, jobs, results, studies, telemetry, tlx
    from gelloforce.app.web.routes.pages import auth as auth_pages
    from gelloforce.app.web.routes.pages import console, operator
    from gelloforce.app.web.routes.pages import jobs as job_pages
    from gelloforce.app.web.routes.pages import tlx as tlx_pages
    from gelloforce.app.web.security.tokens import load_or_create_secret_key
    from gelloforce.app.web.security_headers import SecurityHeaders
    from gelloforce.app.web.templating import STATIC_DIR, build_templates

    settings = settings or Settings()
    app = FastAPI(
        title="gelloforce",
        summary="Force-feedback teleoperation workbench: studies, TLX, jobs, rig control.",
        lifespan=_lifespan,
        docs_url=None,  # served from installed assets by install_api_docs (no CDN)
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.templates = build_templates()
    secret = settings.secret_key or load_or_create_secret_key(settings.data_dir)
    # Signed (itsdangerous), HttpOnly and SameSite=Lax by Starlette's defaults.
    app.add_middleware(
        SessionMiddleware,
        secret_key=secret,
        session_cookie=SESSION_COOKIE,
        max_age=settings.session_max_age_s,
        same_site="lax",
        https_only=False,
    )
    # A JSON body with NaN/Infinity is refused before anything parses it.
    app.add_middleware(NonFiniteJsonGuard)
    # No body is read past its route's size limit (a small one without login).
    app.add_middleware(BodySizeLimit)
    # Outermost, so that a 413 carries them too.
    app.add_middleware(SecurityHeaders)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> FileResponse:
        """What a browser asks for on pages without a <link rel="icon"> (the API docs,
        a JSON answer): the same icon, not a 404 in every server log."""
        return FileResponse(STATIC_DIR / "favicon.svg", media_type="image/svg+xml")

    install_api_docs(app)
    for module in (auth, studies, tlx, results, jobs, control, telemetry):
        app.include_router(module.router)
    for module in (auth_pages, console, tlx_pages, job_pages, operator):
        app.include_router(module.router)
    install_error_handlers(app)
    return app


def _salvage_interrupted(episodes_dir: Path) -> None:
    """Before the control process starts (nothing records yet): recordings a killed
    control process or ``serve`` left as ``.partial`` become episodes marked
    interrupted, with the steps flushed before the kill (episode/salvage.py)."""
    from gelloforce.episode.salvage import salvage_folder

    for result in salvage_folder(episodes_dir):
        log.warning("interrupted recording: %s", result.describe())


def build_state(settings: Settings) -> AppState:
    """Migrate the database and build every long-lived object (no threads started yet)."""
    from gelloforce.app.web.bootstrap import ensure_admin
    from gelloforce.app.web.db import upgrade_all
    from gelloforce.app.web.jobs import JobRunner
    from gelloforce.app.web.state import AppState
    from gelloforce.app.web.supervisor import ControlSupervisor, SupervisorConfig
    from gelloforce.app.web.telemetry import TelemetryHub
    from gelloforce.studies.db import make_engine, session_factory

    settings.data_dir.mkdir(parents=True, exist_ok=True)
    upgrade_all(settings.db_url)
    _salvage_interrupted(settings.episodes_dir)
    engine = make_engine(settings.db_url)
    sessions = session_factory(engine)
    ensure_admin(sessions, settings)
    jobs = JobRunner(
        sessions,
        settings.jobs_dir,
        max_concurrent=settings.max_concurrent_jobs,
        cancel_grace_s=settings.job_cancel_grace_s,
        data_dir=settings.data_dir,
        ray_address=settings.ray_address,
    )
    config = SupervisorConfig(
        command_endpoint=settings.control_command,
        telemetry_endpoint=settings.control_telemetry,
        data_dir=settings.data_dir,
        task=settings.control_task,
        cameras=settings.control_cameras,
        rig_args=tuple(shlex.split(settings.control_rig)),
        episodes_dir=settings.episodes_dir,
    )
    client_factory = _control_client_factory(settings) if settings.start_control else None
    rig = ControlSupervisor(config, client_factory)
    hub = TelemetryHub(queue_size=settings.telemetry_queue_size)
    return AppState(
        settings=settings, engine=engine, sessions=sessions, jobs=jobs, rig=rig, hub=hub
    )


def _control_client_factory(settings: Settings) -> Callable[[], ControlClient]:
    def make() -> ControlClient:
        from gelloforce.control.ipc import ControlClient, ControlEndpoints
        from gelloforce.control.ipc_auth import KEYS_DIRNAME

        # The keys the supervised control process wrote into the data directory.
        endpoints = ControlEndpoints(
            command=settings.control_command,
            telemetry=settings.control_telemetry,
            keys_dir=str(settings.data_dir / KEYS_DIRNAME),
        )
        return ControlClient(endpoints, timeout_s=settings.control_timeout_s)

    return make


def _subscriber_factory(settings: Settings) -> Callable[[], TelemetrySubscriber]:
    def make() -> TelemetrySubscriber:
        from gelloforce.control.ipc import TelemetrySubscriber

        return TelemetrySubscriber(settings.control_telemetry)

    return make


async def _tick_jobs(state: AppState) -> None:
    while True:
        try:
            await asyncio.to_thread(state.jobs.tick)
        except Exception:
            log.exception("job runner tick failed")
        await asyncio.sleep(JOB_TICK_S)


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    from gelloforce.app.web.study_rig import restore_rig
    from gelloforce.app.web.telemetry import TelemetryReader

    settings: Settings = app.state.settings
    state = await asyncio.to_thread(build_state, settings)
    app.state.gf = state
    await asyncio.to_thread(state.jobs.recover)
    tick_task = asyncio.create_task(_tick_jobs(state))
    reader = None
    if settings.start_control:
        # A (re)started control process comes back on its defaults, and after a restart of
        # this server the database may say a step is in progress: put that step's
        # controller back (or mark the step interrupted) before anyone may command the rig.
        state.rig.on_ready.append(lambda: restore_rig(state))
        state.rig.start()
        reader = TelemetryReader(
            state.hub, asyncio.get_running_loop(), _subscriber_factory(settings)
        )
        reader.start()
    if settings.viser_port:
        from gelloforce.app.web.viewer import start_viewer

        state.viewer = await asyncio.to_thread(start_viewer, state, settings)
    try:
        yield
    finally:
        tick_task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await tick_task
        if reader is not None:
            await asyncio.to_thread(reader.stop)
        if state.viewer is not None:
            await asyncio.to_thread(state.viewer.stop)
        await asyncio.to_thread(state.rig.stop)
        state.engine.dispose()
