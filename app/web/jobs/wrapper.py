"""Run one job command and write its exit status to a file, even across a web restart.

The web process is the parent of this wrapper, not of the job; when the web process is
restarted it can no longer ``wait()`` for its old children. The wrapper waits instead
and leaves ``exit_code`` beside the log, so the new web process learns how the job
ended. Usage: ``python -m app.web.jobs.wrapper EXIT_FILE -- ARGV...``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path


def _keep_waiting(_signum: int, _frame: object) -> None:
    """SIGTERM/SIGINT reach the whole process group, the job included; we outlive it to report."""


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--":
        print("usage: python -m app.web.jobs.wrapper EXIT_FILE -- ARGV...", file=sys.stderr)
        return 2
    # Absolute before anything runs: the job may be started in another working directory.
    exit_file = Path(argv[0]).resolve()
    signal.signal(signal.SIGTERM, _keep_waiting)
    signal.signal(signal.SIGINT, _keep_waiting)
    try:
        code = subprocess.call(argv[2:])
    except OSError as exc:
        print(f"could not start {argv[2]!r}: {exc}", file=sys.stderr)
        code = 127
    tmp = exit_file.with_suffix(".tmp")
    try:
        tmp.write_text(f"{code}\n")
        os.replace(tmp, exit_file)  # atomic: a reader sees no file or the whole number
    except OSError as exc:  # say so, but keep the job's own exit status and log last line
        print(f"(wrapper could not write {exit_file}: {exc})", file=sys.stderr)
    return code if code >= 0 else 128 - code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
