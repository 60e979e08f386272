"""Two real processes writing answers to the same SQLite file at once lose nothing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from sqlalchemy import func, select

from gelloforce.studies.models import Participant, TLXResponse
from gelloforce.studies.service import enroll_participant

WORKER = Path(__file__).with_name("concurrent_tlx_worker.py")
REPO_ROOT = Path(__file__).resolve().parents[2]
N_EACH = 25


def test_two_processes_submit_tlx_concurrently(db_url, session, study, tmp_path):
    for prefix in ("X", "Y"):
        for i in range(N_EACH):
            enroll_participant(session, study, f"{prefix}{i:03d}")
    go = tmp_path / "go"
    env = dict(os.environ)  # the interpreter has gelloforce installed
    procs = [
        subprocess.Popen(
            [sys.executable, str(WORKER), db_url, study.name, prefix, str(N_EACH), str(go)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for prefix in ("X", "Y")
    ]
    go.touch()  # release both workers together
    for proc in procs:
        _out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err

    session.expire_all()
    assert session.scalar(select(func.count(TLXResponse.id))) == 2 * N_EACH * 2
    participants = session.scalars(
        select(Participant).where(Participant.study_id == study.id)
    ).all()
    assert len(participants) == 4 * N_EACH
    # Concurrent enrolments never shared a slot, and every full block stays balanced.
    slots = [p.slot_id for p in participants]
    assert len(set(slots)) == len(slots)
    by_slot = sorted(participants, key=lambda p: p.slot_id)
    for b in range(len(by_slot) // study.block_size):
        block = [p.sequence for p in by_slot[b * study.block_size : (b + 1) * study.block_size]]
        assert block.count("AB") == block.count("BA")
