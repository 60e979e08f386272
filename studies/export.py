"""Long-format CSV export of the TLX answers: one row per participant, condition and subscale."""

from __future__ import annotations

import csv
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from gelloforce.studies.models import Participant, Study
from gelloforce.studies.tlx import SUBSCALE_KEYS

LONG_COLUMNS: tuple[str, ...] = (
    "participant",
    "sequence",
    "period",
    "condition",
    "subscale",
    "value",
)


def long_rows(session: Session, study: Study) -> list[tuple[str, str, int, str, str, int]]:
    """The export's rows: (code, "AB"/"BA", period, condition key, subscale, value).

    Withdrawn participants are left out (as in the analysis); demographics never appear.
    Rows come in participant, period, subscale order, so exports diff cleanly.
    """
    keys = {c.id: c.key for c in study.conditions}
    rows: list[tuple[str, str, int, str, str, int]] = []
    participants = session.scalars(
        select(Participant)
        .where(Participant.study_id == study.id, Participant.withdrawn.is_(False))
        .order_by(Participant.id)
    )
    for p in participants:
        period_of = {s.condition_id: s.period for s in p.sessions}
        for r in sorted(p.tlx_responses, key=lambda r: period_of[r.condition_id]):
            for k in SUBSCALE_KEYS:
                rows.append(
                    (
                        p.code,
                        p.sequence,
                        period_of[r.condition_id],
                        keys[r.condition_id],
                        k,
                        getattr(r, k),
                    )
                )
    return rows


def export_long_csv(session: Session, study: Study, path: str | Path) -> int:
    """Write the long-format CSV to ``path``; returns the number of data rows."""
    rows = long_rows(session, study)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(LONG_COLUMNS)
        writer.writerows(rows)
    return len(rows)
