"""`gelloforce serve`: the web app (console, TLX form, jobs, operator view) plus the simulated rig."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gelloforce.app.web.settings import Settings

EPILOG = """\
examples:
  gelloforce serve                                  # sim rig, http://127.0.0.1:8000
  GELLOFORCE_ADMIN_PASSWORD=change-me gelloforce serve --data-dir data
  gelloforce serve --no-control --viser-port 0      # console only (no rig, no 3D view)
  gelloforce serve --host 0.0.0.0 --public-url http://192.168.1.20:8000   # phones on the LAN

The first run creates the experimenter account (GELLOFORCE_ADMIN_USER, default "admin")
with GELLOFORCE_ADMIN_PASSWORD, or prints a generated password once. Every option can
also be set as GELLOFORCE_<NAME> in the environment (see docs/web.md).
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gelloforce.app.web.settings import Settings

    def default(name: str) -> object:
        return Settings.model_fields[name].default

    parser = subparsers.add_parser(
        "serve",
        help="run the web app and the (simulated) control process",
        description="Start the control process (simulated rig by default) and the web app on "
        "127.0.0.1: experimenter console, participant TLX form, results, jobs, operator view.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--data-dir", help=f"SQLite file, episodes, job folders (default {default('data_dir')})"
    )
    parser.add_argument(
        "--host", help=f"bind address (default {default('host')}: this machine only)"
    )
    parser.add_argument("--port", type=int, help=f"web port (default {default('port')})")
    parser.add_argument(
        "--viser-port", type=int, help=f"3D viewer port (default {default('viser_port')}; 0 = off)"
    )
    parser.add_argument("--task", help=f"simulated task (default {default('control_task')})")
    parser.add_argument(
        "--cameras",
        help="cameras recorded from the operator view, e.g. wrist:96x128,scene:96x128 "
        f"(default {default('control_cameras')}; '' for none)",
    )
    parser.add_argument(
        "--no-control", action="store_true", help="do not start the control process (rig offline)"
    )
    parser.add_argument("--public-url", help="base URL for participant links (QR codes)")
    parser.add_argument(
        "--trusted-proxies",
        help="reverse proxies whose X-Forwarded-For is believed (comma-separated addresses; "
        "default none: the client address is the socket's)",
    )
    parser.set_defaults(func=run_serve)


def settings_from_args(args: argparse.Namespace) -> Settings:
    """Environment first (GELLOFORCE_*), then the flags given on the command line."""
    from pydantic import ValidationError

    from gelloforce.app.cli import CommandError
    from gelloforce.app.web.settings import Settings

    overrides = {
        "data_dir": args.data_dir,
        "host": args.host,
        "port": args.port,
        "viser_port": args.viser_port,
        "control_task": args.task,
        "control_cameras": args.cameras,
        "public_base_url": args.public_url,
        "trusted_proxies": args.trusted_proxies,
    }
    if args.no_control:
        overrides["start_control"] = False
    try:
        return Settings(**{k: v for k, v in overrides.items() if v is not None})
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise CommandError(f"bad settings: {problems}") from None


def run_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from gelloforce.app.web.main import create_app

    settings = settings_from_args(args)
    try:
        app = create_app(settings)  # writes the secret key on a first start
        _prepare_data_dir(settings)
    except Exception as exc:  # a full disk or a damaged database said as such, the rest as it is
        from sqlalchemy.exc import DatabaseError

        from gelloforce.app.cli import CommandError
        from gelloforce.app.web.disk_errors import free_space_text, is_disk_full

        full = is_disk_full(exc, settings.data_dir)
        if isinstance(exc, DatabaseError) and not full:
            database = settings.db_url.removeprefix("sqlite:///")
            raise CommandError(
                f"cannot start: the database {database} cannot be read "
                f"({getattr(exc, 'orig', exc)}); it may be damaged. Nothing was changed: "
                "move the file aside (a new, empty database is made at the next start) or "
                "recover what it holds with `sqlite3 FILE .recover`"
            ) from None
        if not full:
            raise
        raise CommandError(
            f"cannot start: the data disk is full ({settings.data_dir}: "
            f"{free_space_text(settings.data_dir)}); free some space and start again "
            "(nothing stored before is lost)"
        ) from None
    print(
        f"gelloforce: open http://{settings.host}:{settings.port}/ (data in {settings.data_dir})",
        flush=True,
    )
    uvicorn.run(app, **uvicorn_options(settings))
    return 0


def _prepare_data_dir(settings: Settings) -> None:
    """The start-up's writes, before uvicorn: the data folder and the databases' migrations
    (the app's lifespan runs them again, a no-op then). Failing here is a sentence; in the
    lifespan it would be uvicorn's traceback."""
    from gelloforce.app.web.db import upgrade_all

    settings.data_dir.mkdir(parents=True, exist_ok=True)
    upgrade_all(settings.db_url)


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """How uvicorn serves the app: the settings' address, our log config, a deadline for
    each request's headers, and forwarded headers believed only from the configured
    proxies (uvicorn believes them from 127.0.0.1 by default, which let any local client
    pick its own address)."""
    from gelloforce.app.web.access_log import uvicorn_log_config
    from gelloforce.app.web.header_timeout import protocol_with_header_timeout

    proxies = settings.trusted_proxies.strip()
    return {
        "host": settings.host,
        "port": settings.port,
        "log_level": "info",
        "log_config": uvicorn_log_config(),
        "ws": "auto",
        # h11 with a deadline for each request's headers (a slow client is closed).
        "http": protocol_with_header_timeout(settings.header_timeout_s),
        "proxy_headers": bool(proxies),
        "forwarded_allow_ips": proxies or None,
    }
