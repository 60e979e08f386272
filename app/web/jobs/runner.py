"""Start, watch, cancel and recover job processes; the database row is the source of truth.

Every job runs as ``python -m app.web.jobs.wrapper EXIT_FILE -- python -m app.cli ...``
in its own session (``start_new_session=True``): its own process group, so a cancel
signals the job and all its children, and a Ctrl-C or restart of the web process does
not reach it. ``tick()`` is called periodically by the web app (and by tests) and does
all state transitions, so there is one place that decides what a job's status is.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gelloforce.app.web.child_env import child_env
from gelloforce.app.web.jobs.kinds import (
    PROGRESS_FILE,
    RUN_DIR_NAME,
    JobParamsError,
    build_argv,
    precheck,
    validate_params,
)
from gelloforce.app.web.jobs.paths import confine_params
from gelloforce.app.web.jobs.procinfo import is_running, process_start_ticks
from gelloforce.app.web.jobs.progress import read_progress, summarize
from gelloforce.app.web.models import Job
from gelloforce.learning.backends.board import STAGES_FILE

ACTIVE_STATUSES = ("queued", "running")
FINAL_STATUSES = ("succeeded", "failed", "cancelled", "lost")
LOG_FILE = "log.txt"
EXIT_FILE = "exit_code"


def _now() -> datetime:
    return datetime.now(UTC)


class JobNotFound(LookupError):
    """No job with that id."""


class JobStateError(RuntimeError):
    """An action the job's status does not allow (e.g. cancelling a finished job)."""


class JobRunner:
    """Owns the job processes of this web process and reconciles the ``app_jobs`` rows."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        jobs_dir: Path,
        *,
        max_concurrent: int = 1,
        cancel_grace_s: float = 5.0,
        data_dir: Path | None = None,
        ray_address: str | None = None,
    ) -> None:
        self._sessions = sessions
        # Absolute: a job runs with its own folder as working directory, so a relative
        # path (the default ./data) would point inside itself (data/jobs/9/data/jobs/9/run).
        self.jobs_dir = Path(jobs_dir).resolve()
        self.data_dir = Path(data_dir).resolve() if data_dir is not None else self.jobs_dir.parent
        """Jobs read their inputs only from here (``app/web/jobs/paths.py``)."""
        self.ray_address = ray_address
        """Given to jobs as RAY_ADDRESS: the cluster of experiments with the ray backend."""
        self.max_concurrent = max_concurrent
        self.cancel_grace_s = cancel_grace_s
        self._children: dict[int, subprocess.Popen[bytes]] = {}

    # -- paths ---------------------------------------------------------------------------
    def job_dir(self, job_id: int) -> Path:
        return self.jobs_dir / str(job_id)

    def log_path(self, job_id: int) -> Path:
        return self.job_dir(job_id) / LOG_FILE

    def progress_path(self, job_id: int) -> Path:
        return self.job_dir(job_id) / RUN_DIR_NAME / PROGRESS_FILE

    # -- actions -------------------------------------------------------------------------
    def submit(self, kind: str, params: Mapping[str, object], user_id: int | None = None) -> Job:
        """Validate and queue a job; it starts at once when a slot is free.

        Raises:
            JobParamsError: unknown kind or bad parameters (nothing is written).
        """
        clean = confine_params(validate_params(kind, params), self.data_dir)
        precheck(kind, clean)
        with self._sessions.begin() as db:
            job = Job(kind=kind, params_json=json.dumps(clean), status="queued", created_by=user_id)
            db.add(job)
            db.flush()
            job_id = job.id
        self.tick()
        return self.get(job_id)

    def cancel(self, job_id: int) -> Job:
        """Queued: cancelled at once. Running: SIGTERM to its group, SIGKILL after the grace."""
        with self._sessions.begin() as db:
            job = self._load(db, job_id)
            if job.status in FINAL_STATUSES:
                raise JobStateError(f"job {job_id} is already {job.status}")
            if job.status == "queued":
                job.status, job.ended_at, job.reason = (
                    "cancelled",
                    _now(),
                    "cancelled before it started",
                )
            elif job.cancel_requested_at is None:
                job.cancel_requested_at = _now()
                job.reason = "cancel requested"
                self._signal_group(job, signal.SIGTERM)
        self.tick()
        return self.get(job_id)

    def get(self, job_id: int) -> Job:
        with self._sessions() as db:
            return self._load(db, job_id)

    def list(self, limit: int = 200) -> list[Job]:
        with self._sessions() as db:
            return list(db.scalars(select(Job).order_by(Job.id.desc()).limit(limit)))

    def progress(self, job_id: int) -> dict[str, object]:
        """Latest step/loss/val loss/ETA plus the loss history for a plot."""
        self.get(job_id)
        points = read_progress(self.progress_path(job_id))
        summary = summarize(points)
        summary["history"] = [
            {k: p.get(k) for k in ("step", "loss", "val_loss")} for p in points if "step" in p
        ]
        return summary

    def stages(self, job_id: int) -> dict[str, object]:
        """An experiment job's stages (state, node, attempt, progress of each cell's stage),
        as its backend last wrote them; no stages for other jobs or before the first."""
        self.get(job_id)
        path = self.job_dir(job_id) / RUN_DIR_NAME / STAGES_FILE
        try:
            board = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):  # not yet, or another kind
            return {"backend": None, "stages": [], "eta": None}
        eta = board.get("eta") or {}
        return {
            "backend": board.get("backend"),
            "stages": board.get("stages", []),
            "eta": eta.get("text") if isinstance(eta, dict) else None,
        }

    def read_log(self, job_id: int, offset: int = 0, max_bytes: int = 65536) -> tuple[str, int]:
        """Log text from byte ``offset`` (at most ``max_bytes``) and the offset to ask next."""
        self.get(job_id)
        return self._read_log_file(job_id, offset, max_bytes)

    def _read_log_file(self, job_id: int, offset: int, max_bytes: int = 65536) -> tuple[str, int]:
        # No database access here: tick() calls it inside its own transaction.
        path = self.log_path(job_id)
        if not path.exists():
            return "", 0
        with path.open("rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            offset = min(max(offset, 0), size)
            fh.seek(offset)
            data = fh.read(max_bytes)
        return data.decode("utf-8", errors="replace"), offset + len(data)

    # -- reconciliation --------------------------------------------------------------------
    def recover(self) -> None:
        """On web start-up: re-attach jobs still running, settle the rest with a reason."""
        with self._sessions.begin() as db:
            for job in db.scalars(select(Job).where(Job.status == "running")):
                if job.pid is not None and is_running(job.pid, job.proc_start_ticks):
                    continue  # re-attached: tick() watches it through /proc from now on
                self._settle_unwatched(job)
        self.tick()

    def tick(self) -> None:
        """Reap finished jobs, escalate overdue cancels, start queued jobs in free slots."""
        with self._sessions.begin() as db:
            running = list(db.scalars(select(Job).where(Job.status == "running")))
            for job in running:
                self._check_running(job)
            self._reap_settled({job.id for job in running if job.status == "running"})
            busy = sum(1 for job in running if job.status == "running")
            queued = db.scalars(select(Job).where(Job.status == "queued").order_by(Job.id))
            for job in queued:
                if busy >= self.max_concurrent:
                    break
                self._start(job)
                busy += job.status == "running"

    # -- internals -----------------------------------------------------------------------
    def _reap_settled(self, still_running: set[int]) -> None:
        """Wait for children whose row another runner settled (no zombies left behind)."""
        for job_id in [j for j in self._children if j not in still_running]:
            if self._children[job_id].poll() is not None:
                del self._children[job_id]

    @staticmethod
    def _load(db: Session, job_id: int) -> Job:
        job = db.get(Job, job_id)
        if job is None:
            raise JobNotFound(f"no job {job_id}")
        return job

    def _start(self, job: Job) -> None:
        job_dir = self.job_dir(job.id)
        (job_dir / RUN_DIR_NAME).mkdir(parents=True, exist_ok=True)
        try:
            # Again at launch: a folder may have become a symlink since it was queued.
            params = confine_params(json.loads(job.params_json), self.data_dir)
        except JobParamsError as exc:
            job.status, job.ended_at, job.reason = "failed", _now(), f"not started: {exc}"
            return
        argv = build_argv(job.kind, params, job_dir / RUN_DIR_NAME)
        wrapped = [
            sys.executable,
            "-m",
            "gelloforce.app.web.jobs.wrapper",
            str(job_dir / EXIT_FILE),
            "--",
            *argv,
        ]
        # No secrets of the web process (GELLOFORCE_*); the Ray cluster, when set.
        env = child_env()
        if self.ray_address:
            env["RAY_ADDRESS"] = self.ray_address
        job.argv_json = json.dumps(argv)
        try:
            with self.log_path(job.id).open("ab") as log:
                proc = subprocess.Popen(
                    wrapped,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    cwd=job_dir,
                    env=env,
                    start_new_session=True,
                )
        except OSError as exc:
            job.status, job.ended_at, job.reason = "failed", _now(), f"could not start: {exc}"
            return
        self._children[job.id] = proc
        job.pid = job.pgid = proc.pid
        job.proc_start_ticks = process_start_ticks(proc.pid)
        job.status, job.started_at = "running", _now()

    def _check_running(self, job: Job) -> None:
        child = self._children.get(job.id)
        if child is not None:
            code = child.poll()
            if code is None:
                self._maybe_escalate(job)
                return
            del self._children[job.id]
            self._end_orphans(job)
            self._finish(job, self._exit_code_file(job.id, default=code))
            return
        # Re-attached after a restart: not our child, watch it through /proc.
        if job.pid is not None and is_running(job.pid, job.proc_start_ticks):
            self._maybe_escalate(job)
            return
        self._settle_unwatched(job)

    def _settle_unwatched(self, job: Job) -> None:
        code = self._exit_code_file(job.id, default=None)
        if code is not None:
            self._finish(job, code)
        elif job.cancel_requested_at is not None:
            self._finish(job, None)
        else:
            job.status, job.ended_at = "lost", _now()
            job.reason = (
                f"process {job.pid} ended while the web app was not watching it and left no exit "
                "status (killed, or the machine restarted)"
                if job.pid is not None
                else "never started"
            )

    def _exit_code_file(self, job_id: int, default: int | None) -> int | None:
        try:
            return int((self.job_dir(job_id) / EXIT_FILE).read_text().strip())
        except (FileNotFoundError, ValueError):
            return default

    def _finish(self, job: Job, code: int | None) -> None:
        job.exit_code, job.ended_at = code, _now()
        if job.cancel_requested_at is not None:
            job.status, job.reason = "cancelled", "cancelled by request"
        elif code == 0:
            job.status = "succeeded"
        else:
            job.status = "failed"
            job.reason = f"exited with code {code}" + self._last_log_line(job.id)

    def _last_log_line(self, job_id: int) -> str:
        path = self.log_path(job_id)
        if not path.exists():
            return ""
        text, _ = self._read_log_file(job_id, max(0, path.stat().st_size - 2000))
        lines = [line for line in text.splitlines() if line.strip()]
        return f": {lines[-1][:300]}" if lines else ""

    def _maybe_escalate(self, job: Job) -> None:
        requested = job.cancel_requested_at
        if requested is not None and (_now() - requested).total_seconds() >= self.cancel_grace_s:
            self._signal_group(job, signal.SIGKILL)

    @staticmethod
    def _end_orphans(job: Job) -> None:
        """The wrapper (the group's leader, our child, just reaped) is gone; whatever is
        left of its process group is the job's own processes without anyone waiting
        for them (the wrapper killed with -9: its command goes on). They are ended:
        otherwise the slot the row frees starts the next job beside them, and cancel
        refuses a job that is "failed". The group cannot be another's: its id stays
        taken while any member lives, and the leader was ours."""
        if job.pgid is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):  # nothing left
            os.killpg(job.pgid, signal.SIGKILL)

    @staticmethod
    def _signal_group(job: Job, sig: signal.Signals) -> None:
        # Never signal a recycled pid: only a group whose leader is still our process.
        if job.pgid is None or job.pid is None or not is_running(job.pid, job.proc_start_ticks):
            return
        with contextlib.suppress(ProcessLookupError):  # already gone; tick() settles the row
            os.killpg(job.pgid, sig)
