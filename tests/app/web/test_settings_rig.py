"""``GELLOFORCE_CONTROL_RIG``: the web app's control process on a real rig."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from gelloforce.app.web.settings import Settings
from gelloforce.app.web.supervisor import SupervisorConfig

RIG = "--follower fr3 --robot 172.16.0.2 --leader-port /dev/ttyUSB0 --calibration gello.toml"


def test_a_real_rig_replaces_sim_in_the_control_command(tmp_path):
    settings = Settings(data_dir=tmp_path, control_rig=RIG)
    argv = SupervisorConfig(
        command_endpoint="tcp://127.0.0.1:1",
        telemetry_endpoint="tcp://127.0.0.1:2",
        data_dir=tmp_path,
        rig_args=tuple(settings.control_rig.split()),
    ).argv()
    assert "--sim" not in argv and argv[argv.index("--robot") + 1] == "172.16.0.2"
    sim = SupervisorConfig("tcp://127.0.0.1:1", "tcp://127.0.0.1:2", tmp_path).argv()
    assert "--sim" in sim


@pytest.mark.parametrize(
    ("rig", "error"),
    [
        ("--sim", "may not set"),
        (RIG + " --data-dir /etc", "may not set"),
        (RIG + " --command=tcp://0.0.0.0:1", "may not set"),
        ("--follower fr3 --robot 172.16.0.2", "needs --robot, --leader-port and --calibration"),
        ("--robot 'unclosed", "closing quotation"),
    ],
)
def test_a_rig_that_takes_the_apps_own_flags_or_is_not_real_is_refused(tmp_path, rig, error):
    with pytest.raises(ValidationError, match=error):
        Settings(data_dir=tmp_path, control_rig=rig)
