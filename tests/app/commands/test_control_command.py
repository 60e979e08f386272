"""`gelloforce control` argument checks that need no process (the process: tests/control)."""

from __future__ import annotations

from gelloforce.app.cli import main


def test_leader_gravity_is_for_the_simulated_rig(capsys):
    assert main(["control", "--leader-gravity", "--compensation"]) == 2
    assert "--leader-gravity is for the simulated rig" in capsys.readouterr().err


def test_a_second_control_process_on_the_same_ports_says_why(tmp_path):
    """Beside a running one (as `serve` starts), a raw ZMQError traceback used to be all
    the user got (issue 30, item 13)."""
    import subprocess
    import sys

    from tests.control.conftest import spawn_control

    first, endpoints = spawn_control("--data-dir", str(tmp_path / "first"))
    try:
        second = subprocess.run(
            [sys.executable, "-m", "gelloforce.app.cli", "control", "--sim", "--task", "nut_assembly",
             "--command", endpoints.command, "--telemetry", endpoints.telemetry,
             "--data-dir", str(tmp_path / "second"), "--max-ticks", "10"],
            capture_output=True, text=True, timeout=240,
            env={**__import__("os").environ, "MUJOCO_GL": "egl"},
        )  # fmt: skip
    finally:
        first.terminate()
        first.wait(timeout=30)
    assert second.returncode == 2, second.stderr
    assert "Another control process is probably running" in second.stderr
    assert "Traceback" not in second.stderr


def test_an_unknown_task_is_named_without_a_traceback(capsys):
    assert main(["control", "--sim", "--task", "none"]) == 2
    assert "unknown task 'none'; valid tasks:" in capsys.readouterr().err
