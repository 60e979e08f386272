"""Settings of the web process, read from the environment (prefix ``GELLOFORCE_``)."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from gelloforce.control.cameras import DEFAULT_CAMERA_SPEC
from gelloforce.control.ipc import ControlEndpoints

#: The control process's endpoints by default: the ones it binds when started alone.
_ENDPOINTS = ControlEndpoints()


class Settings(BaseSettings):
    """Everything ``gelloforce serve`` can be told; the defaults run the simulated rig locally."""

    model_config = SettingsConfigDict(env_prefix="GELLOFORCE_", extra="ignore")

    data_dir: Path = Path("./data")
    """Where the SQLite file, job folders, episodes and logs live."""
    database_url: str | None = None
    """SQLAlchemy URL; default ``sqlite:///<data_dir>/gelloforce.sqlite3`` (shared with studies)."""
    host: str = "127.0.0.1"
    """Bind address of the web server and of Viser. Loopback unless told otherwise."""
    trusted_proxies: str = ""
    """Addresses of reverse proxies whose ``X-Forwarded-For`` is believed (uvicorn's
    ``forwarded_allow_ips``, comma-separated). Empty (the default): the client's address
    is the socket's, so a header cannot move a client out of its login throttle."""
    port: int = Field(default=8000, ge=0, le=65535)
    viser_port: int = Field(default=8080, ge=0, le=65535)
    """Port of the Viser 3D server embedded in the operator page; 0 disables Viser."""
    control_command: str = _ENDPOINTS.command
    """ZeroMQ REQ endpoint of the control process."""
    control_telemetry: str = _ENDPOINTS.telemetry
    """ZeroMQ PUB endpoint of the control process."""
    start_control: bool = True
    """Start and supervise ``gelloforce control --sim``; False runs the app with the rig offline."""
    control_rig: str = ""
    """Arguments of ``gelloforce control`` that select a real rig, e.g. ``--follower fr3
    --robot 172.16.0.2 --leader-port /dev/ttyUSB0 --calibration gello.toml``; empty runs
    the simulated rig (``--sim``). The endpoints and the data directory are the app's."""
    control_task: str = "nut_assembly"
    control_cameras: str = DEFAULT_CAMERA_SPEC
    """Cameras the simulated rig records (``NAME:HxW,...`` as ``gelloforce record --cameras``;
    empty for none). Default: the scene's two cameras (``sim.panda_scene.CAMERAS``), so
    demonstrations recorded from the operator view can be trained on."""
    control_timeout_s: float = Field(default=1.0, gt=0)
    study_images: bool = False
    """Record the cameras in study practice/trial episodes too. Off by default: the
    recorder's writer thread then renders them, which on a two-core machine competes with
    the participant's loop for a core, and a study's measurement does not need them."""
    admin_user: str = "admin"
    """Experimenter account created on the first run when no account exists."""
    admin_password: str | None = None
    """Its password; when unset a random one is generated and printed once."""
    secret_key: str | None = None
    """Key that signs session cookies; default a random key persisted in ``data_dir``."""
    session_max_age_s: int = Field(default=12 * 3600, gt=0)
    #: Seconds a connection may take to send a request's headers (from its opening, or
    #: from the previous response): a client that dribbles them (slowloris) is closed
    #: instead of holding a connection for ever (app/web/header_timeout.py).
    header_timeout_s: float = Field(default=10.0, gt=0, le=300)
    tlx_token_ttl_s: int = Field(default=24 * 3600, gt=0)
    max_concurrent_jobs: int = Field(default=1, ge=1)
    """Jobs beyond this wait as "queued" (training is CPU-heavy)."""
    job_cancel_grace_s: float = Field(default=5.0, ge=0)
    ray_address: str | None = Field(default=None, min_length=1, max_length=300)
    """The Ray cluster (``host:port`` of its head) that experiment jobs with the ``ray``
    backend run on, given to them as ``RAY_ADDRESS`` (docs/cluster.md). None: the
    server's own ``RAY_ADDRESS``, else a cluster on this machine."""
    telemetry_queue_size: int = Field(default=64, ge=1)
    """Samples buffered per browser before the oldest are dropped."""
    public_base_url: str | None = None
    """Base URL written into participant links/QR codes (e.g. the LAN address)."""

    @field_validator("host")
    @classmethod
    def _valid_host(cls, value: str) -> str:
        if value != "localhost":
            try:
                ipaddress.ip_address(value)
            except ValueError as exc:
                raise ValueError(
                    f"host must be an IP address or 'localhost', got {value!r}"
                ) from exc
        return value

    @field_validator("control_rig")
    @classmethod
    def _valid_rig(cls, value: str) -> str:
        import shlex

        args = shlex.split(value)
        owned = {"--sim", "--command", "--telemetry", "--data-dir", "--keys-dir", "--task"}
        taken = sorted(owned & {a.split("=", 1)[0] for a in args})
        if taken:
            raise ValueError(f"control_rig may not set {taken}: the app sets them itself")
        if args and not ({"--robot", "--leader-port", "--calibration"} <= set(args)):
            raise ValueError(
                "control_rig needs --robot, --leader-port and --calibration (a real rig)"
            )
        return value

    @model_validator(mode="after")
    def _fill_database_url(self) -> Settings:
        if not self.database_url:
            self.database_url = f"sqlite:///{self.data_dir / 'gelloforce.sqlite3'}"
        return self

    @property
    def jobs_dir(self) -> Path:
        """One folder per job: log, exit status, outputs."""
        return self.data_dir / "jobs"

    @property
    def episodes_dir(self) -> Path:
        """Episodes recorded from the operator view."""
        return self.data_dir / "episodes"

    @property
    def db_url(self) -> str:
        """The resolved database URL (never None after validation)."""
        url = self.database_url
        if url is None:  # pragma: no cover - filled by the validator
            raise RuntimeError("database_url unresolved")
        return url
