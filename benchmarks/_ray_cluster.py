"""A real Ray cluster on 127.0.0.1 for tests and benchmarks: a head and extra worker
nodes, each a ``ray start`` of its own, on ports picked free, killed by its user.

Every node is started with ``--node-ip-address=127.0.0.1`` and the head is reached at
``127.0.0.1:<port>``; Ray itself advertises the nodes under this machine's own address
(it replaces a loopback address with a reachable one), so ``ray.nodes()`` shows that.

``ray stop`` would stop every Ray process of this user on the machine, so the nodes
are started in a process group of their own and that group is killed, then any
process left holding the cluster's temp folder (found through /proc).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

#: Generous: `ray start` on a loaded 2-core machine takes tens of seconds.
START_TIMEOUT_S = 240.0


def _group_of(pid: int) -> int | None:
    try:
        return os.getpgid(pid)
    except (ProcessLookupError, PermissionError):
        return None


def _parent_of(pid: int) -> int | None:
    try:
        # /proc/<pid>/stat: "pid (comm) state ppid ..."; comm may hold spaces and ")".
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def ray_env(temp_dir: Path) -> dict[str, str]:
    """Environment of the nodes and of drivers started as subprocesses."""
    return {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        # The stage scratch folders of the workers go here, not into the shared /tmp.
        "TMPDIR": str(temp_dir / "scratch"),
        "PYTHONUNBUFFERED": "1",
    }


class LocalRayCluster:
    """Nodes started with ``ray start``; ``address`` is the head's ``127.0.0.1:port``."""

    def __init__(self) -> None:
        # Short: Ray puts Unix sockets under it (108-byte limit on their paths).
        self.temp_dir = Path(tempfile.mkdtemp(prefix="gfray-", dir="/tmp"))
        (self.temp_dir / "scratch").mkdir()
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.env = ray_env(self.temp_dir)
        self._groups: list[int] = []
        self._workers: list[tuple[int, int]] = []
        """(process group, CPUs) of each worker node, in the order they joined."""

    def _start(self, *args: str) -> int:
        ports = [
            f"--{name}={_free_port()}"
            for name in (
                "node-manager-port",
                "object-manager-port",
                "metrics-export-port",
                "dashboard-agent-listen-port",
                "dashboard-agent-grpc-port",
                "runtime-env-agent-port",
            )
        ]
        command = [
            sys.executable,
            "-m",
            "ray.scripts.scripts",
            "start",
            "--node-ip-address=127.0.0.1",
            "--num-gpus=0",
            "--disable-usage-stats",
            *ports,
            *args,
        ]
        proc = subprocess.Popen(
            command,
            env=self.env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self._groups.append(proc.pid)
        try:
            output, _ = proc.communicate(timeout=START_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"ray start failed ({proc.returncode}):\n{output.decode()[-3000:]}")
        return proc.pid

    def start_head(self, num_cpus: int) -> None:
        self._start(
            "--head",
            f"--port={self.port}",
            f"--temp-dir={self.temp_dir}",
            f"--num-cpus={num_cpus}",
            "--include-dashboard=false",
            f"--ray-client-server-port={_free_port()}",
        )

    def add_worker(self, num_cpus: int) -> None:
        group = self._start(f"--address={self.address}", f"--num-cpus={num_cpus}")
        self._workers.append((group, num_cpus))

    def kill_worker(self, index: int = 0) -> int:
        """SIGKILL worker node ``index`` whole, as when its machine is lost: its raylet,
        agents and every worker process they started. Returns its CPUs (for a
        replacement: :meth:`add_worker`)."""
        group, cpus = self._workers.pop(index)
        pids = [int(entry.name) for entry in Path("/proc").iterdir() if entry.name.isdigit()]
        parents = {pid: _parent_of(pid) for pid in pids}
        doomed = {pid for pid in parents if _group_of(pid) == group}
        while True:  # and their descendants, whatever group they put themselves in
            more = {pid for pid, parent in parents.items() if parent in doomed} - doomed
            if not more:
                break
            doomed |= more
        for pid in doomed:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        return cpus

    def wait_for_nodes(self, count: int, timeout_s: float = START_TIMEOUT_S) -> None:
        """Until ``count`` nodes are alive (a driver in a subprocess, not this process)."""
        probe = (
            "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
            "print(sum(n['Alive'] for n in ray.nodes()))"
        )
        deadline = time.monotonic() + timeout_s
        while True:
            out = subprocess.run(
                [sys.executable, "-c", probe, self.address],
                env=self.env,
                capture_output=True,
                text=True,
                timeout=timeout_s,
            )
            alive = out.stdout.strip().splitlines()[-1:] if out.returncode == 0 else []
            if alive and int(alive[0]) >= count:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"{count} Ray nodes not up: {out.stdout}{out.stderr[-2000:]}")
            time.sleep(2.0)

    def processes(self) -> list[int]:
        """Pids of every process of this cluster (its groups, or naming its temp dir)."""
        mine = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            try:
                pgid = os.getpgid(int(entry.name))
                cmdline = (entry / "cmdline").read_bytes()
                environ = (entry / "environ").read_bytes()
            except (OSError, ProcessLookupError):
                continue
            marker = str(self.temp_dir).encode()
            if pgid in self._groups or marker in cmdline or marker in environ:
                mine.append(int(entry.name))
        return mine

    def stage_processes(self) -> dict[int, str]:
        """Worker processes busy with an experiment stage (Ray titles them ray::<task>)."""
        busy = {}
        for pid in self.processes():
            try:
                title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()
            except OSError:
                continue
            if title.startswith(("ray::record/", "ray::train/", "ray::eval/")):
                busy[pid] = title
        return busy

    def free_cpus(self) -> tuple[float, float]:
        """(available, total) CPUs of the cluster, asked by a driver of its own."""
        probe = (
            "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); "
            "print(ray.available_resources().get('CPU', 0), ray.cluster_resources().get('CPU', 0))"
        )
        out = subprocess.run(
            [sys.executable, "-c", probe, self.address],
            env=self.env,
            capture_output=True,
            text=True,
            timeout=300,
            check=True,
        )
        available, total = out.stdout.split()[-2:]
        return float(available), float(total)

    def stop(self) -> None:
        for group in self._groups:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(group, signal.SIGKILL)
        for _ in range(20):
            left = self.processes()
            if not left:
                break
            for pid in left:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.25)
        shutil.rmtree(self.temp_dir, ignore_errors=True)


@contextlib.contextmanager
def local_ray_cluster(
    head_cpus: int = 1, worker_cpus: tuple[int, ...] = (1,)
) -> Iterator[LocalRayCluster]:
    """A head and one worker node per ``worker_cpus`` entry, killed on exit."""
    cluster = LocalRayCluster()
    try:
        cluster.start_head(head_cpus)
        for cpus in worker_cpus:
            cluster.add_worker(cpus)
        cluster.wait_for_nodes(1 + len(worker_cpus))
        yield cluster
    finally:
        cluster.stop()
