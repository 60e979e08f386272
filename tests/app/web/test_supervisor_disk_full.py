"""A full disk under control.log never stops the supervisor reading its child's output.

On a real, small file system (a 64 KiB tmpfs the test mounts): the child writes more
than a pipe holds while the log cannot grow. Before, the thread copying the output died
on ENOSPC, nobody read the pipe, and the child (the control loop) blocked in its next
write for good. Now the child runs to its end, health says why the log is not written,
and freeing space brings the log back without a restart.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from gelloforce.app.web.supervisor import READY_LINE, ControlSupervisor, SupervisorConfig
from tests.app.small_disk import mounted_tmpfs
from tests.waiting import wait_for

CHILD = """
import sys, time, pathlib
go = pathlib.Path(sys.argv[1])
print({ready!r}, flush=True)
for i in range(400):            # 400 KiB: six pipes' worth, six times the file system
    print(f"line {{i:04d}} " + "x" * 1014, flush=True)
while not go.exists():
    time.sleep(0.02)
print("after the space was freed", flush=True)
"""


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    with mounted_tmpfs(tmp_path / "small", "64k") as mount:
        yield mount


def test_a_full_log_disk_never_blocks_the_child_and_recovers_without_restart(
    small_disk: Path, tmp_path: Path
) -> None:
    supervisor = ControlSupervisor(
        SupervisorConfig("tcp://127.0.0.1:1", "tcp://127.0.0.1:2", small_disk)
    )
    go = tmp_path / "go"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(ready=READY_LINE), str(go)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    log_path = small_disk / "control.log"
    ready = threading.Event()
    drain = threading.Thread(target=supervisor._drain, args=(child, log_path, ready), daemon=True)
    drain.start()
    try:
        assert ready.wait(30), "the ready line was not seen"
        wait_for(lambda: supervisor.log_write_failures > 0, 30.0, "a write that fails")
        # The child wrote all 400 KiB: it is waiting for the flag, not blocked in a write.
        wait_for(lambda: supervisor.log_write_failures + _lines(log_path) >= 401, 30.0, "all lines")
        degraded = supervisor.health()["degraded"]
        assert len(degraded) == 1 and str(log_path) in degraded[0]
        assert "No space left on device" in degraded[0] and "MB free there" in degraded[0]
        log_path.unlink()  # the operator frees the space
        go.touch()
        assert child.wait(timeout=30) == 0
        drain.join(timeout=30)
        assert "after the space was freed" in log_path.read_text()
        assert supervisor.health()["degraded"] == []
        assert any("written again" in text for _, text in supervisor.events)
    finally:
        go.touch()
        if child.poll() is None:
            child.kill()


def _lines(path: Path) -> int:
    try:
        return len(path.read_text().splitlines())
    except FileNotFoundError:
        return 0
