"""The experiment's time left from its stages' measured rates (learning/backends/eta.py)."""

from __future__ import annotations

from gelloforce.learning.backends.eta import EtaEstimator, format_duration


def _stage(key: str, kind: str, state: str, step=None, total=None) -> dict:
    return {"key": key, "kind": kind, "state": state, "step": step, "total": total}


def test_rates_since_first_seen_shared_by_parallel_legs() -> None:
    eta = EtaEstimator(parallel=2)
    board = [
        _stage("record/t", "record", "done"),
        _stage("train/a", "train", "running", 3000, 6000),  # resumed at 3000
        _stage("train/b", "train", "running", 0, 6000),
        _stage("train/c", "train", "pending"),
        _stage("eval/a", "eval", "pending"),
    ]
    first = eta.update(board, now=1000.0)
    assert first.eta_s is None and first.text().startswith("ETA: after the first")
    board[1]["step"], board[2]["step"] = 3100, 100  # 100 steps in 10 s: 10 steps/s each
    later = eta.update(board, now=1010.0)
    # train: (6000-3100) + (6000-100) + 6000 for the pending one = 14800 steps at 10/s,
    # shared by 2 processes: 740 s; the evaluation is not measured yet.
    assert later.eta_s == 740.0
    assert later.unknown_kinds == ["eval"] and "eval not measured yet" in later.text()
    assert later.stages_done == 1 and later.stages_total == 5
    assert later.running == ["train/a 3100/6000", "train/b 100/6000"]
    assert format_duration(3725) == "1 h 02 min" and format_duration(600) == "10 min"
