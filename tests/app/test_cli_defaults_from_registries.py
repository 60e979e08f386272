"""Issue 29 item 2, the rest: the CLI's follower kinds, the control endpoints, the
loop's defaults and the real rig's scheduling options come from one place each
(``control.follower.FOLLOWERS``, ``control.ipc.ControlEndpoints``, ``control.loop.LoopConfig``,
``app.commands.options``), so a new robot kind, another default port or gain is one edit,
seen by every command and by serve."""

from __future__ import annotations

from pathlib import Path

import pytest

from gelloforce.app.cli import build_parser
from gelloforce.app.web.settings import Settings
from gelloforce.control import follower as followers
from gelloforce.control.ipc import ControlEndpoints

FOLLOWER_COMMANDS = ("control", "record", "eval")


def _subcommand(parser, name):
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[name]


def _action(parser, command: str, dest: str):
    return next(a for a in _subcommand(parser, command)._actions if a.dest == dest)


def test_a_follower_kind_added_to_the_registry_is_offered_by_every_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(followers.FOLLOWERS, "fr3_duo", followers.FOLLOWERS["fr3"])
    parser = build_parser()
    for command in FOLLOWER_COMMANDS:
        action = _action(parser, command, "follower")
        assert action.choices == sorted(followers.FOLLOWERS), command
        assert action.default == followers.DEFAULT_FOLLOWER
    assert parser.parse_args(["control", "--follower", "fr3_duo"]).follower == "fr3_duo"


def test_the_control_endpoints_have_one_default() -> None:
    defaults = ControlEndpoints()
    parser = build_parser()
    assert _action(parser, "control", "command_endpoint").default == defaults.command
    assert _action(parser, "control", "telemetry_endpoint").default == defaults.telemetry
    settings = Settings(data_dir="unused")
    assert (settings.control_command, settings.control_telemetry) == (
        defaults.command,
        defaults.telemetry,
    )


LOOP_COMMANDS = ("control", "record", "eval")


def test_the_loop_defaults_are_loop_configs_in_every_command() -> None:
    from gelloforce.control.feedback.registry import law_names
    from gelloforce.control.loop import LoopConfig

    defaults = LoopConfig()
    parser = build_parser()
    for command in LOOP_COMMANDS:
        assert _action(parser, command, "controller").default == defaults.controller, command
        assert tuple(_action(parser, command, "controller").choices) == law_names(), command
        assert _action(parser, command, "k_f").default == defaults.k_f, command
    for command in ("control", "record"):
        assert _action(parser, command, "rate_hz").default == defaults.rate_hz, command


def test_a_changed_loop_default_reaches_every_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one edit: LoopConfig's field default; no command restates it."""
    from gelloforce.control.loop import LoopConfig

    monkeypatch.setattr(LoopConfig.__dataclass_fields__["k_f"], "default", 0.011)
    monkeypatch.setattr(LoopConfig.__dataclass_fields__["rate_hz"], "default", 100.0)
    parser = build_parser()
    for command in LOOP_COMMANDS:
        assert _action(parser, command, "k_f").default == 0.011, command
    assert parser.parse_args(["control"]).rate_hz == 100.0
    assert "default 0.011" in _action(parser, "record", "k_f").help


def test_the_real_rig_scheduling_options_are_the_same_in_control_and_record() -> None:
    parser = build_parser()
    for dest in ("leader_bus", "realtime_setup", "cpu_latency"):
        control, record = (_action(parser, c, dest) for c in ("control", "record"))
        assert (control.choices, control.default, control.help) == (
            record.choices,
            record.default,
            record.help,
        ), dest


def test_an_experiment_runs_table_is_four_tasks_by_default_everywhere() -> None:
    """The CLI, the web job form and the runner's config all default to Table I's four
    simulated tasks (once they defaulted to the two that were simulated first)."""
    from gelloforce.app.web.jobs.kinds import ExperimentParams
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.paper_protocol import PAPER_SETTINGS
    from gelloforce.sim.task_names import TABLE_I_TASKS

    assert ExperimentConfig().tasks == TABLE_I_TASKS
    default = ",".join(TABLE_I_TASKS)
    assert _action(build_parser(), "experiment", "tasks").default == default
    assert ExperimentParams().tasks == default == PAPER_SETTINGS["tasks"]


#: ``gelloforce experiment``'s option dests and the ExperimentConfig field each sets.
EXPERIMENT_CLI_FIELDS = {
    "seeds": "seeds",
    "rollouts": "rollouts",
    "episodes": "episodes",
    "preset": "preset",
    "max_seconds": "rollout_seconds",
    "dart": "dart_fraction",
    "miss_fraction": "miss_fraction",
    "parallel_runs": "parallel_runs",
    "select_rollouts": "select_rollouts",
    "snapshots": "snapshots",
    "execution": "execution",
    "ensemble_decay": "ensemble_decay",
    "rollout_mode": "rollout_mode",
    "policy": "policy",
    "demo_seed_start": "demo_seed_start",
    "selection_seed_start": "selection_seed_start",
    "report_seed_start": "report_seed_start",
    "power_rates": "power_rates",
    "power_seed_sd": "power_seed_sd",
}
#: The web form's experiment fields and the ExperimentConfig field each sets.
EXPERIMENT_WEB_FIELDS = {
    "seeds": "seeds",
    "rollouts": "rollouts",
    "episodes": "episodes",
    "preset": "preset",
    "dart": "dart_fraction",
    "miss_fraction": "miss_fraction",
    "diagnostic": "diagnostic",
    "select_rollouts": "select_rollouts",
    "snapshots": "snapshots",
    "ensemble_decay": "ensemble_decay",
    "parallel_runs": "parallel_runs",
}


def test_the_experiments_defaults_are_experiment_configs_in_the_cli_and_the_form() -> None:
    """One truth: no option of `gelloforce experiment` and no field of the web form
    restates a default of ExperimentConfig (they once were literals beside it)."""
    from gelloforce.app.web.jobs.kinds import ExperimentParams
    from gelloforce.learning.experiment import ExperimentConfig

    config = ExperimentConfig()
    args = build_parser().parse_args(["experiment", "--out", "unused"])
    for dest, name in EXPERIMENT_CLI_FIELDS.items():
        assert getattr(args, dest) == getattr(config, name), dest
    assert args.diagnostic == config.diagnostic and not args.expert_variation
    assert args.tasks == ",".join(config.tasks) and args.inputs == ",".join(config.inputs)
    cameras = ",".join(f"{n}:{h}x{w}" for n, (h, w) in config.cameras.items())
    assert args.cameras == cameras
    form = ExperimentParams()
    for field, name in EXPERIMENT_WEB_FIELDS.items():
        assert getattr(form, field) == getattr(config, name), field
    assert form.tasks == args.tasks and form.inputs == args.inputs


def test_a_changed_experiment_default_reaches_the_cli(monkeypatch: pytest.MonkeyPatch) -> None:
    from gelloforce.learning.experiment import ExperimentConfig

    monkeypatch.setattr(ExperimentConfig.__dataclass_fields__["select_rollouts"], "default", 7)
    monkeypatch.setattr(ExperimentConfig.__dataclass_fields__["ensemble_decay"], "default", 0.2)
    args = build_parser().parse_args(["experiment", "--out", "unused"])
    assert (args.select_rollouts, args.ensemble_decay) == (7, 0.2)


def test_the_web_form_launches_the_design_of_table1_cpu_v5(tmp_path) -> None:
    """Filled in as results/table1_cpu_v5's command, the form's job runs that command:
    its argv parses to the same options as the command typed in a shell."""
    from gelloforce.app.web.jobs.kinds import build_argv

    v5 = {
        "tasks": "nut_assembly,door_opening,drawer_opening,whiteboard_erasing",
        "preset": "cpu",
        "episodes": "200",
        "dart": "0.5",
        "miss_fraction": "0.2",
        "diagnostic": "true",
        "ensemble_decay": "0.1",
        "seeds": "3",
        "rollouts": "15",
        "select_rollouts": "10",
        "snapshots": "4",
        "parallel_runs": "2",
        "workers": "2",
    }
    argv = build_argv("experiment", v5, tmp_path / "run")
    assert argv[1:3] == ["-m", "gelloforce.app.cli"]
    from_form = build_parser().parse_args(argv[3:])
    typed = build_parser().parse_args(
        "experiment --tasks nut_assembly,door_opening,drawer_opening,whiteboard_erasing "
        "--inputs position,position+force --preset cpu --episodes 200 --dart 0.5 "
        "--miss-fraction 0.2 --diagnostic --ensemble-decay 0.1 --seeds 3 --rollouts 15 "
        f"--select-rollouts 10 --snapshots 4 --parallel-runs 2 --workers 2 --out {tmp_path / 'run'} "
        "--no-progress-bar".split()
    )
    assert vars(from_form) == vars(typed)


def test_the_eval_forms_rollout_modes_are_the_registrys() -> None:
    from typing import get_args

    from gelloforce.app.web.jobs.kinds import EvalParams, build_argv
    from gelloforce.learning.rollout_modes import ROLLOUT_MODES

    modes = get_args(EvalParams.model_fields["rollout_mode"].annotation)
    assert modes == ROLLOUT_MODES and EvalParams(run="r").rollout_mode == ROLLOUT_MODES[0]
    argv = build_argv("eval", {"run": "r", "rollout_mode": "operator_hand"}, Path("out"))
    assert build_parser().parse_args(argv[3:]).rollout_mode == "operator_hand"


def test_the_rollout_defaults_have_one_source() -> None:
    """Rollouts per policy, their time limit, ACT's ensembling m and k_f: one constant
    each, read by evaluate(), ExperimentConfig, `gelloforce eval` and the web form."""
    import inspect

    from gelloforce.app.web.jobs.kinds import EvalParams
    from gelloforce.control.feedback.gain_limits import DEFAULT_K_F
    from gelloforce.learning import evaluate as evaluate_module
    from gelloforce.learning.act.ensembling import ACT_ENSEMBLE_DECAY
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.rollout_modes import DEFAULT_ROLLOUT_SECONDS, DEFAULT_ROLLOUTS

    signature = inspect.signature(evaluate_module.evaluate).parameters
    expected = {
        "rollouts": DEFAULT_ROLLOUTS,
        "max_duration_s": DEFAULT_ROLLOUT_SECONDS,
        "ensemble_decay": ACT_ENSEMBLE_DECAY,
        "k_f": DEFAULT_K_F,
    }
    assert {k: signature[k].default for k in expected} == expected
    config = ExperimentConfig()
    assert (config.rollouts, config.rollout_seconds) == (DEFAULT_ROLLOUTS, DEFAULT_ROLLOUT_SECONDS)
    assert (config.ensemble_decay, config.k_f) == (ACT_ENSEMBLE_DECAY, DEFAULT_K_F)
    args = build_parser().parse_args(["eval", "--run", "r", "--task", "nut_assembly"])
    assert (args.rollouts, args.max_seconds) == (DEFAULT_ROLLOUTS, DEFAULT_ROLLOUT_SECONDS)
    assert args.ensemble_decay == ACT_ENSEMBLE_DECAY
    assert EvalParams(run="r").rollouts == DEFAULT_ROLLOUTS


def test_the_train_commands_schedule_defaults_are_train_configs() -> None:
    """Validation and checkpoint intervals: TrainConfig's, not restated by the CLI."""
    from gelloforce.learning.train_config import TrainConfig

    args = build_parser().parse_args(["train", "--data", "d", "--out", "o"])
    assert args.val_every == TrainConfig.val_every_steps
    assert args.checkpoint_every == TrainConfig.checkpoint_every_steps


def test_train_has_one_default_preset_in_the_cli_and_the_form() -> None:
    """`gelloforce train` and the web app's train job start the same recipe unless told
    (the CLI said `paper`, ACT's GPU network, while the form said `cpu`)."""
    from gelloforce.app.web.jobs.kinds import TrainParams
    from gelloforce.learning.act.config import DEFAULT_PRESET, PRESETS

    args = build_parser().parse_args(["train", "--data", "d", "--out", "o"])
    assert args.preset == TrainParams(data="d").preset == DEFAULT_PRESET
    assert DEFAULT_PRESET in PRESETS


def test_the_recording_defaults_are_the_demonstration_settings_everywhere() -> None:
    """`gelloforce record`'s scripted recipe (episodes, first seed, DART share, clock),
    the experiment's recording stage and the loop they record with start from one
    definition each: DemonstrationSettings for the recipe, LoopConfig for the loop."""
    from dataclasses import fields

    from gelloforce.control.loop import LoopConfig
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.sim.demonstration_settings import DemonstrationSettings

    recipe = DemonstrationSettings(task="nut_assembly")
    args = build_parser().parse_args(["record", "--task", "nut_assembly", "--out", "o"])
    assert (args.episodes, args.seed_start, args.dart, args.clock) == (
        recipe.episodes,
        recipe.seed_start,
        recipe.dart_fraction,
        recipe.clock,
    )
    loop = {f.name: f.default for f in fields(LoopConfig)}
    assert (recipe.controller, recipe.k_f, recipe.rate_hz) == (
        loop["controller"],
        loop["k_f"],
        loop["rate_hz"],
    )
    experiment = ExperimentConfig()
    assert (experiment.episodes, experiment.dart_fraction, experiment.k_f) == (
        recipe.episodes,
        recipe.dart_fraction,
        recipe.k_f,
    )


def test_the_recorded_camera_size_has_one_default() -> None:
    """A bare camera name on the command line, the operator view's recording (the web
    app) and the experiment record the same cameras at the same size (a bare name used
    to mean 96x128 while the rest recorded 48x64: such episodes cannot be trained on
    together), and the names are the simulated scene's."""
    from gelloforce.app.commands.options import parse_cameras
    from gelloforce.control.cameras import DEFAULT_CAMERA_HW, DEFAULT_CAMERA_NAMES
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.sim.panda_scene import CAMERAS

    everywhere = {name: DEFAULT_CAMERA_HW for name in DEFAULT_CAMERA_NAMES}
    assert parse_cameras(",".join(DEFAULT_CAMERA_NAMES)) == everywhere
    assert parse_cameras(Settings(data_dir="unused").control_cameras) == everywhere
    assert ExperimentConfig().cameras == everywhere
    assert tuple(CAMERAS) == DEFAULT_CAMERA_NAMES


def test_every_command_that_opens_a_gello_bus_offers_the_same_baud() -> None:
    """`control` and `record` on a real rig could not change the bus speed at all, so a
    GELLO that `leader doctor --baud 1000000` reached did not answer them."""
    from gelloforce.control.dynamixel.constants import BAUD_RATE_VALUE, GELLO_BAUD_BPS

    parser = build_parser()
    for command in ("control", "record", "virtual-gello"):
        action = _action(parser, command, "baud")
        assert action.default == GELLO_BAUD_BPS and action.choices == sorted(BAUD_RATE_VALUE)
    args = parser.parse_args(["control", "--leader-port", "/dev/ttyUSB0", "--baud", "1000000"])
    assert args.baud == 1_000_000
    with pytest.raises(SystemExit):
        parser.parse_args(["control", "--baud", "12345"])  # not a Dynamixel rate


def test_the_practice_time_has_one_default() -> None:
    """The practice per condition: the study spec's default, which the REST schema, the
    database column, the console's form and `study create` read (each said 120)."""
    from gelloforce.app.web.schemas.studies import StudyCreate
    from gelloforce.studies.models import Study
    from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S

    assert StudyCreate.model_fields["practice_duration_s"].default == DEFAULT_PRACTICE_DURATION_S
    assert Study.__table__.c.practice_duration_s.default.arg == DEFAULT_PRACTICE_DURATION_S
    create = _subcommand(_subcommand(build_parser(), "study"), "create")
    practice = next(a for a in create._actions if a.dest == "practice_s")
    assert f"default {DEFAULT_PRACTICE_DURATION_S:g}" in practice.help
    # The console's page: tests/app/web/routes/test_studies_routes.py.


def test_serve_and_control_help_say_the_defaults_that_apply() -> None:
    """Help strings are built from the settings they describe, not restated numbers."""
    from gelloforce.control.follower.pylibfranka_follower import STALE_AFTER_S
    from gelloforce.control.realtime_setup import CPU_LATENCY_CHOICES

    parser = build_parser()
    settings = Settings(data_dir="unused")
    defaults = Settings.model_fields
    assert f"default {defaults['port'].default}" in _action(parser, "serve", "port").help
    assert f"default {settings.control_task}" in _action(parser, "serve", "task").help
    assert f"default {STALE_AFTER_S:g}" in _action(parser, "control", "robot_timeout_s").help
    assert tuple(_action(parser, "control", "cpu_latency").choices) == CPU_LATENCY_CHOICES


def test_the_policy_a_run_deploys_has_one_default_everywhere() -> None:
    """`gelloforce eval`, the web app's eval job, evaluate(), ACTPolicy.load, the policy
    file lookup and an experiment without selection rollouts: one default policy (eval
    said best while the experiment said last)."""
    import inspect

    from gelloforce.app.web.jobs.kinds import EvalParams, build_argv
    from gelloforce.learning import checkpoint, evaluate
    from gelloforce.learning.experiment import ExperimentConfig
    from gelloforce.learning.policy import ACTPolicy
    from gelloforce.learning.policy_choice import DEFAULT_POLICY

    defaults = {
        "eval": build_parser().parse_args(["eval", "--run", "r", "--task", "t"]).policy,
        "experiment": build_parser().parse_args(["experiment", "--out", "o"]).policy,
        "ExperimentConfig": ExperimentConfig().policy,
        "web form": EvalParams(run="r").policy,
        "evaluate": inspect.signature(evaluate.evaluate).parameters["which"].default,
        "ACTPolicy.load": inspect.signature(ACTPolicy.load).parameters["which"].default,
        "policy_path": inspect.signature(checkpoint.policy_path).parameters["which"].default,
    }
    assert defaults == dict.fromkeys(defaults, DEFAULT_POLICY)
    argv = build_argv("eval", {"run": "r", "policy": "selected"}, Path("out"))
    assert build_parser().parse_args(argv[3:]).policy == "selected"
    with pytest.raises(ValueError):
        EvalParams(run="r", policy="step")
