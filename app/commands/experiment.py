"""`gelloforce eval` and `gelloforce experiment`: rollouts and the paper's Table I."""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.app.commands.options import (
    CAMERA_SOURCE_HELP,
    add_follower_argument,
    add_loop_arguments,
)

if TYPE_CHECKING:
    from gelloforce.learning.robot_eval import RobotRollout

#: How ``eval --robot`` queries the policy: in the tick (the first, the default) or on a
#: thread of its own (learning/threaded_policy_leader.py).
POLICY_QUERY_CHOICES = ("tick", "thread")

EVAL_EXAMPLE = """examples:
  gelloforce eval --run runs/nut_pf_s0 --task nut_assembly --rollouts 15 --video runs/nut_pf_s0/rollout.gif
  # on the real robot (the policy leads, you label each rollout):
  gelloforce eval --run runs/drawer_pf_s0 --task drawer_opening --rollouts 10 \\
      --robot 172.16.0.2 --follower panda --camera-source wrist=/dev/video0,scene=/dev/video2
"""
EXPERIMENT_EXAMPLE = """examples (the paper's Table I; resumes if interrupted):
  gelloforce experiment --tasks nut_assembly,door_opening --inputs position,position+force \\
      --seeds 3 --rollouts 15 --out runs/table1
  # every stage a task on a Ray cluster, artefacts on a filesystem all nodes mount:
  gelloforce experiment --seeds 3 --rollouts 15 --backend ray --ray-address 10.0.0.1:6379 \\
      --out /shared/gelloforce/table1
"""


def _eval_device(args: argparse.Namespace) -> str:
    from gelloforce.learning.seeding import resolve_device

    try:
        return str(resolve_device(getattr(args, "device", "cpu")))
    except (RuntimeError, ValueError) as exc:
        raise CommandError(f"--device: {exc}") from None


def run_eval(args: argparse.Namespace) -> int:
    from gelloforce.learning.evaluate import evaluate

    if not (Path(args.run) / "config.json").exists():
        raise CommandError(f"{args.run} is not a training run (no config.json)")
    args.policy = _resolved_policy(args.run, args.policy)
    if args.robot:
        return _eval_on_robot(args)
    if args.camera_source or args.record_dir:
        raise CommandError("--camera-source and --record-dir are for rollouts on a robot (--robot)")
    if getattr(args, "policy_query", POLICY_QUERY_CHOICES[0]) != POLICY_QUERY_CHOICES[0]:
        raise CommandError(
            "--policy-query thread is for rollouts on a robot (--robot): simulated rollouts "
            "query inside the tick, on the simulation's own clock"
        )
    try:
        result = evaluate(
            args.run,
            args.task,
            args.rollouts,
            controller=args.controller,
            k_f=args.k_f,
            execution=args.execution,
            video_path=args.video,
            progress=not args.no_progress_bar,
            max_duration_s=args.max_seconds,
            ensemble_decay=args.ensemble_decay,
            query_period=args.query_period,
            which=args.policy,
            progress_dir=_eval_progress_dir(args.out),
            precision=getattr(args, "precision", None),
            rollout_mode=args.rollout_mode,
            batch=args.rollout_batch,
            device=_eval_device(args),
            latency_ticks=getattr(args, "query_latency_ticks", None),
        )
    except (ValueError, FileNotFoundError, KeyError) as exc:
        raise CommandError(str(exc)) from None
    for r in result.rollouts:
        why = f"  ({r['fault']})" if r.get("fault") else ""
        print(
            f"  {'ok  ' if r['success'] else 'FAIL'} seed {r['seed']}  "
            f"{r['sim_duration_s']:.1f} s{why}"
        )
    print(
        f"success rate {100 * result.success_rate:.0f}% ({len(result.rollouts)} rollouts, {args.task})"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(result.to_dict(), indent=2, default=str))
    return 0


def _resolved_policy(run: str, which: str) -> str:
    """``selected`` as the policy it names (said once), any other name as it is."""
    from gelloforce.learning.policy_choice import SELECTED, reported_policy

    if which != SELECTED:
        return which
    try:
        chosen = reported_policy(run)
    except ValueError as exc:
        raise CommandError(f"--policy selected: {exc}") from None
    print(f"policy: {chosen} (what the run's experiment reported for this leg)")
    return chosen


def _eval_on_robot(args: argparse.Namespace) -> int:
    """Interactive: the experimenter resets the scene, starts, stops and labels each rollout."""
    import sys
    import threading

    from gelloforce.app.commands.options import real_camera_sources
    from gelloforce.control.cameras import CameraError, CameraSet
    from gelloforce.control.clock import RealTimeClock
    from gelloforce.control.follower import FollowerError, make_follower
    from gelloforce.control.loop import LoopConfig, TeleopLoop
    from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
    from gelloforce.control.safety import EngageRefused
    from gelloforce.learning.evaluate import camera_sizes, trained_rate_hz
    from gelloforce.learning.policy import ACTPolicy
    from gelloforce.learning.policy_leader import (
        PolicyLeader,
        PolicyTooSlowError,
        check_query_fits,
    )
    from gelloforce.learning.robot_eval import evaluate_on_robot
    from gelloforce.learning.threaded_policy_leader import ThreadedPolicyLeader

    if getattr(args, "query_latency_ticks", None) is not None:
        raise CommandError(
            "--query-latency-ticks is for simulated rollouts: on a robot the lag is what "
            "each query takes (--policy-query thread)"
        )
    if not sys.stdin.isatty():
        raise CommandError("evaluation on a robot is interactive; run it in a terminal")
    try:
        policy = ACTPolicy.load(
            args.run,
            which=args.policy,
            execution=args.execution,
            ensemble_decay=args.ensemble_decay,
            query_period=args.query_period,
            precision=getattr(args, "precision", None),
            device=_eval_device(args),
        )
        sizes = {name: camera_sizes(args.run)[name] for name in policy.camera_names}
        rate_hz = trained_rate_hz(args.run)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    sources = real_camera_sources(sizes, args.camera_source)
    cameras = follower = None
    try:
        cameras = CameraSet(sources)
        follower = make_follower(args.follower, hostname=args.robot)
        follower.connect()
    except (CameraError, FollowerError, ValueError) as exc:
        if cameras is not None:
            cameras.close()
        raise CommandError(str(exc)) from None
    try:
        leader = (
            ThreadedPolicyLeader(policy, follower, cameras.render, sizes)
            if getattr(args, "policy_query", "tick") == "thread"
            else PolicyLeader(policy, follower, cameras.render, sizes)
        )
        # in the tick: refuse a query that cannot keep up; on its thread: one that takes
        # longer than a chunk lasts
        query_s = check_query_fits(leader, rate_hz)
    except (PolicyTooSlowError, ValueError) as exc:
        follower.disconnect()
        cameras.close()
        raise CommandError(str(exc)) from None
    lag = (
        f"; on its own thread, actions lag by about {max(1, math.ceil(query_s * rate_hz))} tick(s)"
        if getattr(args, "policy_query", "tick") == "thread"
        else ""
    )
    print(
        f"policy query {query_s * 1e3:.1f} ms on {policy.device} "
        f"(a tick: {1e3 / rate_hz:.0f} ms{lag})"
    )
    # No GELLO in the loop: no feedback law. Limits, ramp-in and collision guard stay on.
    # At the rate the policy's actions were recorded at, as in simulation.
    loop = TeleopLoop(
        leader,
        follower,
        LoopConfig(rate_hz=rate_hz, controller="none"),
        clock=RealTimeClock(rate_hz),
    )
    recorder = None
    if args.record_dir:
        recording = RecordingConfig(cameras=sizes, record_hz=rate_hz)
        recorder = EpisodeRecorder(rate_hz, recording, cameras)
        loop.listeners.append(recorder.on_sample)
    stop = threading.Event()

    # One reader of stdin at a time: the thread waiting for "stop early" must be done
    # before the verdict is asked, or it would swallow the experimenter's answer.
    stopper: list[threading.Thread] = []

    def wait_for_start(i: int) -> None:
        input(f"Rollout {i + 1}/{args.rollouts}: reset the scene, then press Enter to start... ")
        print(f"running; press Enter to stop early (it stops by itself after {args.max_seconds} s)")

        def wait_for_enter() -> None:
            input()
            stop.set()

        stopper[:] = [threading.Thread(target=wait_for_enter, daemon=True)]
        stopper[0].start()

    def judge(rollout: RobotRollout) -> bool:
        print(f"rollout ended ({rollout.ended_by}) after {rollout.duration_s:.1f} s")
        if stopper and stopper[0].is_alive():
            print("press Enter to continue")
            stopper[0].join()
        return input("Success? [y/n]: ").strip().lower().startswith("y")

    try:
        loop.run(lambda: False, max_ticks=loop.config.bias_calibration_ticks)  # start-up
        result = evaluate_on_robot(
            loop,
            leader,
            args.run,
            args.task,
            args.rollouts,
            args.max_seconds,
            wait_for_start,
            judge,
            recorder=recorder,
            record_dir=args.record_dir,
            stop_event=stop,
        )
    except EngageRefused as exc:
        raise CommandError(f"not engaged: {exc}") from None
    finally:
        leader.disconnect()
        follower.disconnect()
        cameras.close()
    print(
        f"success rate {100 * result.success_rate:.0f}% ({len(result.rollouts)} rollouts, {args.task})"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(result.to_dict(), indent=2))
    return 0


def run_experiment_cmd(args: argparse.Namespace) -> int:
    from gelloforce.app.commands.options import parse_cameras
    from gelloforce.learning.backends import ExperimentError, make_backend
    from gelloforce.learning.experiment import ExperimentConfig, run_experiment
    from gelloforce.learning.storage import StorageError

    if args.backend != "ray" and (args.ray_address or args.max_retries is not None):
        raise CommandError("--ray-address and --max-retries are for --backend ray")
    options = {}
    if args.backend == "ray":
        options["address"] = args.ray_address
        if args.max_retries is not None:
            options["max_retries"] = args.max_retries

    if args.paper_protocol:
        _apply_paper_protocol(args)
    if args.restore_from:
        _restore(args.restore_from, args.out)
    try:
        config = ExperimentConfig(
            tasks=tuple(t.strip() for t in args.tasks.split(",") if t.strip()),
            inputs=tuple(i.strip() for i in args.inputs.split(",") if i.strip()),
            seeds=args.seeds,
            rollouts=args.rollouts,
            episodes=args.episodes,
            preset=args.preset,
            steps=args.steps,
            cameras=parse_cameras(args.cameras),
            rollout_seconds=args.max_seconds,
            dart_fraction=args.dart,
            expert_variation=args.expert_variation,
            miss_fraction=args.miss_fraction,
            miss_tasks=None
            if args.miss_tasks is None
            else tuple(t.strip() for t in args.miss_tasks.split(",") if t.strip()),
            diagnostic=args.diagnostic,
            execution=args.execution,
            ensemble_decay=args.ensemble_decay,
            rollout_mode=args.rollout_mode,
            query_period=args.query_period,
            policy=args.policy,
            record_workers=args.workers,
            parallel_runs=args.parallel_runs,
            select_rollouts=args.select_rollouts,
            snapshots=args.snapshots,
            demo_seed_start=args.demo_seed_start,
            selection_seed_start=args.selection_seed_start,
            report_seed_start=args.report_seed_start,
            **({} if args.rollout_batch is None else {"rollout_batch": args.rollout_batch}),
            power_rates=args.power_rates,
            power_seed_sd=args.power_seed_sd,
        )
        backend = make_backend(args.backend, **options)
        report = run_experiment(
            config, args.out, progress=not args.no_progress_bar, backend=backend
        )
    except (ValueError, FileNotFoundError, ExperimentError, StorageError) as exc:
        raise CommandError(str(exc)) from None
    print(report["table"])
    print(
        f"wall time {report['wall_s'] / 60:.1f} min this sitting, "
        f"{report['total_wall_s'] / 3600:.2f} h over {len(report['sittings'])} sitting(s); "
        f"results in {args.out}/table1.md, "
        "table1.csv, table1.png"
    )
    return 0


def _restore(src: str, out: str) -> None:
    from gelloforce.learning.experiment_record import RecordError, restore_record

    try:
        written = restore_record(src, out)
    except (RecordError, FileNotFoundError) as exc:
        raise CommandError(str(exc)) from None
    legs = sum(rel.startswith("eval/") for rel in written)
    print(f"restored {len(written)} file(s) from {src} into {out}: {legs} evaluated leg(s)")


def run_experiment_record(args: argparse.Namespace) -> int:
    from gelloforce.learning.experiment_record import RecordError, save_record

    try:
        written = save_record(args.out, args.to)
    except (RecordError, FileNotFoundError) as exc:
        raise CommandError(str(exc)) from None
    for rel in written:
        print(rel)
    print(f"{len(written)} file(s) of {args.out}'s record written to {args.to}")
    return 0


def _apply_paper_protocol(args: argparse.Namespace) -> None:
    """Set the paper's settings on ``args`` and print what changed and what still differs."""
    from gelloforce.learning.act.backbone import find_imagenet_weights
    from gelloforce.learning.paper_protocol import apply_paper_settings, remaining_differences

    for change in apply_paper_settings(args):
        print(f"--paper-protocol: {change}")
    for difference in remaining_differences(find_imagenet_weights() is not None):
        print(f"--paper-protocol: still differs: {difference}")


def _eval_progress_dir(out: str | None) -> Path | None:
    """progress.jsonl goes beside ``--out`` (the jobs page reads it there), unless that folder
    is a training run, whose own progress.jsonl must not be overwritten."""
    if not out:
        return None
    folder = Path(out).parent
    return None if (folder / "config.json").exists() else folder


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gelloforce.control.cameras import camera_spec
    from gelloforce.learning.rollout_modes import DEFAULT_ROLLOUT_SECONDS, DEFAULT_ROLLOUTS

    p = sub.add_parser(
        "eval",
        help="roll a trained policy out: in a simulated task through the FP loop, or on a robot",
        epilog=EVAL_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--run", required=True, help="training run directory")
    p.add_argument("--task", required=True)
    p.add_argument("--rollouts", type=int, default=DEFAULT_ROLLOUTS)
    add_loop_arguments(p, rate=False)
    _execution_options(p)
    p.add_argument("--video", help="save the first rollout as an animated GIF")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=DEFAULT_ROLLOUT_SECONDS,
        help="time limit of a rollout (s)",
    )
    p.add_argument("--out", help="write per-rollout results as JSON")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--robot", help="robot address: roll out on the real robot (interactive)")
    add_follower_argument(p)
    p.add_argument("--camera-source", help=CAMERA_SOURCE_HELP)
    p.add_argument("--record-dir", help="robot: keep every rollout as an episode here")
    p.add_argument(
        "--policy-query",
        choices=POLICY_QUERY_CHOICES,
        default=POLICY_QUERY_CHOICES[0],
        help="robot: tick (the network runs inside the real-time tick, as the simulated "
        "rollouts evaluate it; refused when a query takes over half a tick) or thread (on "
        "a thread of its own: the tick never waits, the actions lag by about a query; "
        "temporal ensembling only)",
    )
    p.add_argument(
        "--query-latency-ticks",
        type=int,
        metavar="N",
        help="simulated rollouts: use each chunk N ticks after its observation, the lag "
        "of a robot whose queries take N ticks on their own thread (--robot "
        "--policy-query thread); default: queried inside the tick, as Table I",
    )
    p.set_defaults(func=run_eval)

    from gelloforce.learning.experiment import config_default as d

    p = sub.add_parser(
        "experiment",
        help="record, train and evaluate every task x inputs x seed; write Table I",
        epilog=EXPERIMENT_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--tasks",
        default=",".join(d("tasks")),
        help="comma-separated (default: Table I's four, all simulated)",
    )
    p.add_argument("--inputs", default=",".join(d("inputs")))
    p.add_argument("--seeds", type=int, default=d("seeds"))
    p.add_argument("--rollouts", type=int, default=d("rollouts"))
    p.add_argument("--episodes", type=int, default=d("episodes"))
    p.add_argument(
        "--preset", default=d("preset"), help="ACT preset (small: CPU minutes; paper: GPU)"
    )
    p.add_argument("--steps", type=int, help="training steps (default: the preset's)")
    p.add_argument("--cameras", default=camera_spec(d("cameras")), help="(default %(default)s)")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=d("rollout_seconds"),
        help="time limit of a rollout (s)",
    )
    p.add_argument(
        "--dart",
        type=float,
        default=d("dart_fraction"),
        metavar="FRACTION",
        help="demos with DART noise",
    )
    p.add_argument("--expert-variation", action="store_true", help="operator-like experts")
    p.add_argument(
        "--miss-fraction",
        type=float,
        metavar="FRACTION",
        help="demos whose first grasp is missed on purpose and recovered (default: the "
        "expert's own, 0; 0.15 with --expert-variation)",
    )
    p.add_argument(
        "--miss-tasks",
        metavar="TASKS",
        help="comma-separated tasks whose demos get --miss-fraction's planted misses, the "
        "others none (default: every task); e.g. drawer_opening,whiteboard_erasing",
    )
    p.add_argument(
        "--diagnostic",
        action="store_true",
        help="also train/roll out the learner that reads object poses instead of images",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="processes recording demonstrations at once (default: CPU count)",
    )
    p.add_argument(
        "--parallel-runs",
        type=int,
        default=d("parallel_runs"),
        help="legs (train + evaluate one policy) at once, one process each, the cores "
        "shared among them (2 on a 2-core CPU with the small/cpu presets: about 2x)",
    )
    p.add_argument(
        "--select-rollouts",
        type=int,
        default=d("select_rollouts"),
        help="choose each run's policy among --snapshots by this many rollouts (0: --policy)",
    )
    p.add_argument(
        "--snapshots", type=int, default=d("snapshots"), help="policies kept per run for it"
    )
    _seed_range_options(p)
    p.add_argument(
        "--paper-protocol",
        action="store_true",
        help="the paper's settings: 25 demonstrations (22/3 split), 3 training seeds x 15 "
        "rollouts, the paper preset (chunk 50), temporal ensembling m 0.01, rollouts in the "
        "leader's place; overrides those options, printing each change and what still "
        "differs (learning/paper_protocol.py)",
    )
    _execution_options(p)
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="where stages run: this machine, or a Ray cluster (docs/cluster.md)",
    )
    p.add_argument(
        "--ray-address",
        help="the Ray head as host:port (default: RAY_ADDRESS, a cluster started on this "
        "machine by `ray start`, else a new one-machine cluster)",
    )
    p.add_argument(
        "--max-retries",
        type=int,
        help="Ray: reruns of a stage whose worker was lost (default 2)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="results folder; with --backend ray also a shared path or an fsspec URL",
    )
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument(
        "--restore-from",
        metavar="DIR",
        help="first bring an experiment record saved with `experiment-record` into "
        "--out (a fresh machine: evaluated legs are not redone)",
    )
    # The options shared with `eval` default to the experiment's own values here.
    p.set_defaults(
        func=run_experiment_cmd,
        policy=d("policy"),
        execution=d("execution"),
        ensemble_decay=d("ensemble_decay"),
        rollout_mode=d("rollout_mode"),
    )

    p = sub.add_parser(
        "experiment-record",
        help="keep an experiment's record (evaluations, costs, report) where it outlives "
        "the machine",
        description="Copy the small files that hold an experiment's answer and cost "
        "(eval/, selection/, the trainings' progress, the recordings' seconds, the "
        "sittings, the report) from its folder into DIR. `gelloforce experiment "
        "--restore-from DIR` brings them back on a fresh machine.",
    )
    p.add_argument("--out", required=True, help="the experiment's folder")
    p.add_argument("--to", required=True, metavar="DIR", help="where to keep its record")
    p.set_defaults(func=run_experiment_record)


def _rate_pair(text: str) -> tuple[float, float]:
    """``A,B``: two success rates in [0, 1] (argparse type of --power-rates)."""
    try:
        rates = tuple(float(part) for part in text.split(","))
    except ValueError:
        rates = ()
    if len(rates) != 2 or not all(0.0 <= r <= 1.0 for r in rates):
        raise argparse.ArgumentTypeError(f"expected two rates in [0, 1] as A,B, got {text!r}")
    return rates[0], rates[1]


def _seed_range_options(p: argparse.ArgumentParser) -> None:
    """The scene-seed protocol (learning/seed_ranges.py) and the stated power's rates."""
    from gelloforce.learning.experiment import config_default as d

    p.add_argument(
        "--demo-seed-start",
        type=int,
        default=d("demo_seed_start"),
        help="first demonstration seed (the next --episodes are recorded)",
    )
    p.add_argument(
        "--selection-seed-start",
        type=int,
        default=d("selection_seed_start"),
        help="first seed of the --select-rollouts rollouts that choose a policy",
    )
    p.add_argument(
        "--report-seed-start",
        type=int,
        default=d("report_seed_start"),
        help="first seed of Table I's --rollouts (default 2000: 1000-1019 are development "
        "seeds); the three ranges must be disjoint",
    )
    p.add_argument(
        "--power-rates",
        type=_rate_pair,
        default=d("power_rates"),
        metavar="A,B",
        help="success rates whose detection power is stated before the run (default: the "
        "paper's drawer, 0.62,0.93)",
    )
    p.add_argument(
        "--power-seed-sd",
        type=float,
        default=d("power_seed_sd"),
        help="between-seed spread (logit scale) assumed for that power (default 0)",
    )


def _policy_choice(text: str) -> str:
    """A policy name (learning.policy_choice): best, last, step<N> or selected."""
    from gelloforce.learning.policy_choice import POLICY_FORMS, is_policy_name

    if is_policy_name(text):
        return text
    raise argparse.ArgumentTypeError(f"expected {POLICY_FORMS} (e.g. step3000), got {text!r}")


def _execution_options(p: argparse.ArgumentParser) -> None:
    from gelloforce.learning.act.ensembling import ACT_ENSEMBLE_DECAY, SCHEDULERS
    from gelloforce.learning.policy_choice import DEFAULT_POLICY
    from gelloforce.learning.rollout_modes import DEFAULT_ROLLOUT_BATCH, ROLLOUT_MODES

    p.add_argument(
        "--execution",
        choices=sorted(SCHEDULERS),
        default="temporal_ensembling",
        help="; ".join(f"{k}: {v}" for k, v in SCHEDULERS.items()),
    )
    p.add_argument(
        "--ensemble-decay",
        type=float,
        default=ACT_ENSEMBLE_DECAY,
        help=f"temporal ensembling's m (ACT: {ACT_ENSEMBLE_DECAY})",
    )
    p.add_argument("--query-period", type=int, help="receding horizon's n (default k // 5)")
    p.add_argument(
        "--rollout-mode",
        choices=ROLLOUT_MODES,
        default=ROLLOUT_MODES[0],
        help="simulated rollouts: leader (the policy's targets replace the leader, as "
        "deployed; no feedback) or operator_hand (they move the simulated hand on the "
        "virtual GELLO, FP feedback on; earlier results); a robot is always led",
    )
    p.add_argument(
        "--rollout-batch",
        type=int,
        help="simulated rollouts run side by side in one process with their policy "
        "queries batched (leader mode; each is the rollout it would be alone, up to "
        f"float rounding; default {DEFAULT_ROLLOUT_BATCH}, on the hand 1)",
    )
    p.add_argument(
        "--precision",
        choices=["fp32", "bf16", "auto"],
        help="precision of each model query (default: the one it was trained at, where "
        "this machine runs it fast)",
    )
    p.add_argument(
        "--device",
        default="auto",
        help="where the policy runs: cpu, cuda or auto (default: cuda where present)",
    )
    p.add_argument(
        "--policy",
        type=_policy_choice,
        default=DEFAULT_POLICY,
        metavar="{best,last,step<N>,selected}",
        help="which policy of the run: last (the weights after the last step), best "
        "(lowest validation loss, which does not rank closed-loop behaviour), the "
        "snapshot kept at step N, or selected: the one the run's experiment reported "
        f"for its leg (its selection rollouts' choice) (default {DEFAULT_POLICY})",
    )
