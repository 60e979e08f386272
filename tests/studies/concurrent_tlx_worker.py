"""Worker process for test_concurrency.py: enrol and answer TLX in a shared SQLite file.

Usage: python concurrent_tlx_worker.py DB_URL STUDY PREFIX COUNT GO_FILE
Waits for GO_FILE to appear so that both workers start writing at the same moment.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


def main(url: str, study_name: str, prefix: str, count: int, go_file: Path) -> int:
    from gelloforce.studies.answers import submit_tlx
    from gelloforce.studies.db import make_engine, session_factory
    from gelloforce.studies.service import enroll_participant, get_participant, get_study

    engine = make_engine(url)
    Session = session_factory(engine)
    deadline = time.monotonic() + 60
    while not go_file.exists():
        if time.monotonic() > deadline:
            return 3
        time.sleep(0.005)
    with Session() as session:
        study = get_study(session, study_name)
        for i in range(count):
            code = f"{prefix}{i:03d}"
            # Answers for a participant the parent enrolled, and a fresh enrolment each.
            pre = get_participant(session, study, code)
            for key in ("A", "B"):
                value = (5 * (i + (key == "B"))) % 105
                submit_tlx(
                    session,
                    pre,
                    key,
                    dict.fromkeys(
                        ("mental", "physical", "temporal", "performance", "effort", "frustration"),
                        value,
                    ),
                )
            enroll_participant(session, study, f"{prefix}new{i:03d}")
    engine.dispose()
    return 0


if __name__ == "__main__":
    url, study_name, prefix, count, go = sys.argv[1:6]
    sys.exit(main(url, study_name, prefix, int(count), Path(go)))
