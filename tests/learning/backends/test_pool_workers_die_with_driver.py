"""A leg's worker does not outlive the experiment's process: SIGKILL to the driver alone
(not its process group) ends the pool's workers too, so no orphan goes on training into
a folder that the next sitting removes or resumes (learning/backends/local.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.waiting import wait_for

DRIVER = textwrap.dedent(
    """
    import multiprocessing, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from pathlib import Path

    from gelloforce.learning.backends.local import _die_with_driver

    def work(path):
        Path(path).write_text(str(os.getpid()))
        time.sleep(600)

    if __name__ == "__main__":
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(1, mp_context=context, initializer=_die_with_driver, initargs=(os.getpid(),)) as pool:
            pool.submit(work, sys.argv[1]).result()
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead too (its parent, the killed driver, will not reap it here).
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(") ")[-1][0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_workers_die_when_the_driver_is_killed(tmp_path: Path) -> None:
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    pid_file = tmp_path / "worker.pid"
    driver = subprocess.Popen([sys.executable, str(script), str(pid_file)])
    try:
        worker = int(wait_for(lambda: pid_file.exists() and pid_file.read_text(), 120, "a worker"))
        assert _alive(worker)
        os.kill(driver.pid, signal.SIGKILL)  # the driver alone, as an OOM kill would
        driver.wait(timeout=30)
        wait_for(lambda: not _alive(worker), 60, "the worker to die with its driver")
    finally:
        if driver.poll() is None:
            driver.kill()
