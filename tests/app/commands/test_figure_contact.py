"""`gelloforce figure contact` (the paper's Fig. 2): the CSV says what the figure shows."""

from __future__ import annotations

import csv

import numpy as np

from gelloforce.app.cli import main


def _column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    return np.array([float(r[name]) for r in rows])


def test_contact_figure_leader_current_opposes_the_push_under_fp_only(tmp_path, capsys) -> None:
    assert main(["figure", "contact", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "contact.png").stat().st_size > 10_000
    with open(tmp_path / "contact.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    by = {c: [r for r in rows if r["controller"] == c] for c in ("none", "fp")}
    assert len(by["none"]) == len(by["fp"]) > 200  # 6 s at 50 Hz each
    for j in (2, 4):
        # `none`: nothing ever reaches the leader, even pressed hard into the block.
        assert np.all(_column(by["none"], f"leader_goal_current_j{j}_ma") == 0.0)
        assert np.abs(_column(by["none"], f"tau_ext_true_j{j}_nm")).max() > 5.0
        fp = by["fp"]
        held = _column(fp, "press_fraction") == 1.0
        free = (_column(fp, "press_fraction") == 0.0) & (_column(fp, "t_s") < 1.0)
        current = _column(fp, f"leader_goal_current_j{j}_ma")
        tau_l = _column(fp, f"tau_leader_j{j}_nm")
        tau_ext = _column(fp, f"tau_ext_j{j}_nm")
        tau_true = _column(fp, f"tau_ext_true_j{j}_nm")
        sign = _column(fp, f"servo_sign_j{j}")
        # Contact: a steady current of a few hundred mA; free motion: next to none
        # (the deadband lets through at most a few mA of sensor noise)...
        assert np.median(np.abs(current[held])) > 100.0
        assert np.abs(current[free]).max() < 0.05 * np.median(np.abs(current[held]))
        # ...whose torque opposes the torque the follower pushes the block with
        # (tau_l = -k_f tau_ext), sent in the servo's own direction.
        assert np.all(np.sign(tau_l[held]) == -np.sign(tau_true[held]))
        assert np.all(np.sign(current[held]) == sign[held] * np.sign(tau_l[held]))
        # The estimate follows the simulator's contact torque while the contact lasts.
        assert (
            np.median(np.abs(tau_ext[held] - tau_true[held])) < 0.1 * np.abs(tau_true[held]).max()
        )
    assert "fp: peak leader current" in capsys.readouterr().out


def test_contact_figure_refuses_a_gain_of_zero(tmp_path, capsys) -> None:
    assert main(["figure", "contact", "--k-f", "0", "--out", str(tmp_path)]) == 2
    assert "--k-f must be > 0" in capsys.readouterr().err
