"""One example of every control-process message, for the tests that send or read them."""

from __future__ import annotations

from typing import Any

from gelloforce.control import messages as msg

#: Arguments for each command that needs some (the others take none).
COMMAND_ARGS: dict[str, dict[str, Any]] = {
    "set_controller": {"name": "fp"},
    "set_kf": {"k_f": 0.015},
    "set_compensation": {"on": True},
    "set_hand_target": {"q_rad": [0.1] * 7, "gripper": 0.5},
    "reset_task": {"seed": 7},
    "start_episode": {"out_dir": "data/eps", "metadata": {"operator": "p01", "n": [1, 2]}},
    "stop_episode": {"success": True},
}


def every_command() -> list[msg.Command]:
    return [cls(**COMMAND_ARGS.get(name, {})) for name, cls in msg.COMMANDS.items()]


def telemetry(tick: int = 0, **changes: Any) -> msg.Telemetry:
    """A plausible telemetry sample (simulation fields filled)."""
    fields: dict[str, Any] = {
        "t_s": tick * 0.02,
        "tick": tick,
        "q_leader": [0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78],
        "gripper_leader": 0.1,
        "q_follower": [0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78],
        "gripper_follower": 0.1,
        "q_target": [0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78],
        "tau_ext": [0.5] * 7,
        "tau_ext_true": [0.4] * 7,
        "leader_goal_current_ma": [-7.5] * 8,
        "leader_present_current_ma": [-6.0] * 8,
        "tau_leader": [-0.0075] * 7,
        "engaged": True,
        "estop": False,
        "fault": None,
        "controller": "fp",
        "k_f": 0.015,
        "overruns": 0,
        "bus_errors": 0,
        "stage_us": {"leader_read": 800.0, "feedback": 20.0},
        "measured_rate_hz": 50.0,
        "recording": False,
        "episode_steps": 0,
        "task": "nut_assembly",
        "hand_target": [0.0] * 7,
        "object_qpos": [0.0] * 16,
    }
    fields.update(changes)
    return msg.Telemetry(**fields)


def status(**changes: Any) -> msg.ControlStatus:
    fields: dict[str, Any] = {
        "engaged": False,
        "estop": False,
        "fault": None,
        "controller": "fp",
        "k_f": 0.015,
        "k_f_max": 0.1,
        "k_f_safe_max": 0.02,
        "passivity_guard": True,
        "rate_hz": 50.0,
        "overruns": 0,
        "bus_errors": 0,
        "tick": 100,
        "bias_calibrated": True,
        "measured_rate_hz": 49.9,
        "recording": False,
        "episode_steps": 0,
        "recording_aborted": None,
        "task": "nut_assembly",
        "sim": True,
        "can_recover": False,
        "bus": {"reads": 100, "timeouts": 0},
        "compensation": False,
        "realtime": "SCHED_FIFO 60; CPU wake-up latency held at <= 0 us (/dev/cpu_dma_latency)",
    }
    fields.update(changes)
    return msg.ControlStatus(**fields)
