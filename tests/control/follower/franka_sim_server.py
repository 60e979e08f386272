"""franka-sim for the tests: its own virtual environment, a server on 127.0.0.1.

franka-sim (PyPI, 1.1.7) implements the Franka network protocol, so unmodified
pylibfranka connects to it as to an FR3. It pins numpy 1.26 and mujoco < 3.3, which
clash with the project's, so it lives in a venv of its own: ``$GELLOFORCE_FRANKA_SIM_VENV``
or ``.venv-franka-sim`` at the repository root (``.ci/run`` builds it; built here on
first use when missing, skipped only if that fails). The server runs
``tools/fr3_sim/serve.py``: bound to 127.0.0.1 only, the mesh-less FR3,
the FCI's motion-limit checks on. The communication-constraint check (abort after 20
lost command cycles) is off by default here: on a loaded 2-core machine franka-sim
itself falls behind real time (logged down to 0.33x) and then counts its own stalls as
the client's lost cycles; ``GELLOFORCE_FRANKA_SIM_COMM_CONSTRAINTS=1`` turns it on.

libfranka always connects to TCP port 1337 (and 1338 for the gripper), so only one
server can serve an address at a time: a lock file serialises the tests that use one,
across pytest processes too.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SERVE = ROOT / "tools" / "fr3_sim" / "serve.py"
FRANKA_SIM_REQUIREMENT = "franka-sim==1.1.7"
HOST = "127.0.0.1"
LOCK_PATH = Path(tempfile.gettempdir()) / "gelloforce-franka-sim-1337.lock"


def venv_dir() -> Path:
    return Path(os.environ.get("GELLOFORCE_FRANKA_SIM_VENV", ROOT / ".venv-franka-sim"))


def franka_sim_python() -> tuple[Path | None, str]:
    """The franka-sim venv's interpreter (building the venv if missing), or None and why."""
    venv = venv_dir()
    python = venv / "bin" / "python"
    check = [str(python), "-c", "import franka_sim"]
    if python.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return python, ""
    try:
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "-q", FRANKA_SIM_REQUIREMENT],
            check=True,
            capture_output=True,
            timeout=900,
        )
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        detail = getattr(exc, "stderr", b"") or b""
        return None, (
            f"franka-sim's venv {venv} could not be built ({exc}; "
            f"{detail.decode(errors='replace')[-300:]}); build it with: python3 -m venv {venv} "
            f"&& {venv}/bin/pip install {FRANKA_SIM_REQUIREMENT}"
        )
    return python, ""


def _nice_up() -> None:
    with contextlib.suppress(OSError):
        os.nice(-10)


class FrankaSim:
    """One franka-sim server process on 127.0.0.1 (see the module docstring)."""

    def __init__(self, python: Path, log_path: Path, *extra: str) -> None:
        self.host = HOST
        self.log_path = log_path
        self._log = open(log_path, "w")  # noqa: SIM115 - closed in stop()
        # A file, not a pipe: a full pipe would block the server's 1 kHz threads.
        # Niced up where allowed: franka-sim steps its physics in Python at 1 kHz, and a
        # simulated robot that falls behind real time delays every torque it applies
        # (measured at 0.33x on a loaded 2-core machine, which made the arm unstable).
        if os.environ.get("GELLOFORCE_FRANKA_SIM_COMM_CONSTRAINTS") != "1":
            extra = ("--no-comm-constraints", *extra)
        self.process = subprocess.Popen(
            [str(python), str(SERVE), "--host", HOST, *extra],
            preexec_fn=_nice_up,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 60.0
        while "franka-sim ready on" not in self.log():
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"franka-sim did not start:\n{self.log()[-3000:]}")
            time.sleep(0.05)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def kill(self) -> None:
        """Kill the server outright (SIGKILL): a robot that vanishes mid-motion."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGKILL)
            self.process.wait(10)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()
        self._log.close()


@contextlib.contextmanager
def franka_sim_lock() -> Iterator[None]:
    """Held while a test owns 127.0.0.1:1337 (libfranka's fixed port)."""
    with open(LOCK_PATH, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@contextlib.contextmanager
def running_franka_sim(python: Path, log_dir: Path, *extra: str) -> Iterator[FrankaSim]:
    with franka_sim_lock():
        server = FrankaSim(python, log_dir / "franka-sim.log", *extra)
        try:
            yield server
        finally:
            server.stop()
