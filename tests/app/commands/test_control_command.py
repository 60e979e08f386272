"""`gelloforce control` argument checks that need no process (the process: tests/control)."""

from __future__ import annotations

from gelloforce.app.cli import main


def test_leader_gravity_is_for_the_simulated_rig(capsys):
    assert main(["control", "--leader-gravity", "--compensation"]) == 2
    assert "--leader-gravity is for the simulated rig" in capsys.readouterr().err
