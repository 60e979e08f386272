"""`gelloforce record`, `replay` and `dataset info/export/import`: demonstrations with force,
at 50 Hz."""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from gelloforce.app.cli import CommandError
from gelloforce.app.commands.options import (
    CAMERA_SOURCE_HELP,
    add_baud_argument,
    add_follower_argument,
    add_loop_arguments,
    add_realtime_arguments,
    hardware_rig_from_args,
    parse_cameras,
    use_realtime_setup,
)

if TYPE_CHECKING:
    from gelloforce.control.loop import TeleopLoop
    from gelloforce.control.rig import Rig
    from gelloforce.episode.reader import Episode
    from gelloforce.sim.rig import SimRig

T = TypeVar("T")

RECORD_EXAMPLE = """examples:
  # 25 scripted demonstrations of the nut task through the full FP loop, with two cameras:
  gelloforce record --task nut_assembly --episodes 25 --operator scripted --controller fp \\
      --cameras wrist:48x64,scene:48x64 --out data/nut
  # a person on a real GELLO + Panda (Enter starts/stops each episode):
  gelloforce record --task drawer_opening --episodes 10 --operator human --controller fp \\
      --leader-port /dev/ttyUSB0 --calibration gello.toml --robot 172.16.0.2 --out data/drawer
"""


def _loop_for(rig: Rig, args: argparse.Namespace, clock: str) -> TeleopLoop:
    from gelloforce.sim.demonstrations import make_loop

    try:
        return make_loop(rig, args.controller, args.k_f, args.rate_hz, clock)
    except ValueError as exc:
        raise CommandError(str(exc)) from None


def _metadata(args: argparse.Namespace, operator: str) -> dict[str, object]:
    from gelloforce.episode.metadata import software_version

    return {
        "task": args.task,
        "operator": operator,
        "controller": args.controller,
        "k_f": args.k_f,
        "rate_hz": args.rate_hz,
        "software_version": software_version(),
    }


def record(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise CommandError("--episodes must be >= 1")
    cameras = parse_cameras(args.cameras)
    if args.operator == "scripted":
        return _record_scripted(args, cameras)
    return _record_human(args, cameras)


def _record_scripted(args: argparse.Namespace, cameras: dict[str, tuple[int, int]]) -> int:
    from gelloforce.sim.demonstration_settings import DemonstrationSettings
    from gelloforce.sim.demonstrations import record_demonstrations

    try:
        settings = DemonstrationSettings(
            task=args.task,
            episodes=args.episodes,
            controller=args.controller,
            k_f=args.k_f,
            rate_hz=args.rate_hz,
            clock=args.clock,
            cameras=cameras,
            seed_start=args.seed_start,
            expert_variation=args.expert_variation,
            miss_fraction=args.miss_fraction,
            dart_fraction=args.dart,
        )
        summary = record_demonstrations(
            settings, args.out, progress=not args.no_progress_bar, workers=args.workers
        )
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    for seed, ok in zip(summary["seeds"], summary["outcomes"], strict=True):
        print(f"  {'ok  ' if ok else 'FAIL'} seed {seed}")
    print(
        f"success rate {summary['successes']}/{summary['episodes']} = "
        f"{100 * summary['success_rate']:.0f}% ({args.task}, {args.controller}, k_f={args.k_f})"
    )
    return 0


def _record_human(args: argparse.Namespace, cameras: dict[str, tuple[int, int]]) -> int:
    """A person teleoperates in real time; Enter starts and stops each episode."""
    from gelloforce.control.cameras import CameraError
    from gelloforce.control.dynamixel.errors import DynamixelError
    from gelloforce.control.follower.base import FollowerError
    from gelloforce.control.recorder import EpisodeRecorder, RecordingConfig
    from gelloforce.sim.tasks import make_task

    if not sys.stdin.isatty() and not args.yes:
        raise CommandError("--operator human is interactive; run it in a terminal")
    try:
        task = make_task(args.task)
    except KeyError as exc:
        raise CommandError(str(exc)) from None
    if args.camera_source and not args.leader_port:
        raise CommandError("--camera-source is for the real rig (with --leader-port)")
    if args.leader_bus != "auto" and not args.leader_port:
        raise CommandError("--leader-bus is for the real rig (with --leader-port)")
    rig: Rig
    try:
        if args.leader_port:
            rig = hardware_rig_from_args(args, cameras)
        else:
            from gelloforce.sim.rig import SimRigConfig, build_sim_rig

            rig = build_sim_rig(SimRigConfig(task=args.task if task.simulated else None))
    except (DynamixelError, FollowerError, CameraError, FileNotFoundError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    loop = _loop_for(rig, args, "realtime")
    from gelloforce.control.clock import RealTimeClock
    from gelloforce.control.realtime_setup import (
        LOOP_PRIORITY,
        CpuLatencyRequest,
        holds_cpu_latency,
    )

    latency = CpuLatencyRequest(0)
    if isinstance(loop.clock, RealTimeClock) and use_realtime_setup(
        args.realtime_setup, args.rate_hz, real_rig=bool(args.leader_port)
    ):
        loop.clock.realtime_priority = LOOP_PRIORITY  # taken by the loop's thread at start
        if holds_cpu_latency(args.rate_hz, args.cpu_latency) and not latency.open():
            print(f"warning: {latency.describe()}", file=sys.stderr)
    recorder = EpisodeRecorder(
        args.rate_hz, RecordingConfig(cameras=cameras), rig if cameras else None
    )
    loop.listeners.append(recorder.on_sample)
    stop = threading.Event()
    thread = threading.Thread(target=loop.run, args=(stop.is_set,), daemon=True)
    thread.start()
    print(f"task: {task.success_criterion}")
    try:
        input("Align GELLO with the robot, then press Enter to engage... ")
        loop.submit(loop.engage)
        for i in range(args.episodes):
            input(f"Episode {i + 1}/{args.episodes}: press Enter to start recording... ")
            meta = {**_metadata(args, "human"), "sim": not args.leader_port}
            # Each change flips at a tick boundary; the file work is waited for here.
            loop.submit(functools.partial(recorder.request_start, args.out, meta)).result(30)
            input("Recording. Press Enter to stop... ")
            answer = input("Success? [y]es / [n]o / [d]iscard: ").strip().lower()[:1]
            if answer == "d":
                loop.submit(recorder.request_discard).result(30)
                print("discarded")
            else:
                try:
                    stopping = loop.submit(functools.partial(recorder.request_stop, answer == "y"))
                    result = stopping.result(60)
                except RuntimeError as exc:  # e.g. a camera stopped mid-episode
                    print(f"episode not saved: {exc}")
                    continue
                print(f"saved {result['path']} ({result['steps']} steps)")
    finally:
        stop.set()
        thread.join(timeout=5)
        latency.close()
        recorder.close()
        rig.close()
    return 0


def replay(args: argparse.Namespace) -> int:
    """Play an episode's actions back in simulation and report how it went.

    By default the actions go straight into the follower (what the follower did, without
    the leader): the tracking error against the recorded follower. With
    ``--through-loop`` they become the operator's hand targets and pass through the whole
    stack, GELLO, the bus and the FP loop included, as a policy's outputs do in
    ``gelloforce eval``: does an exact copy of the demonstration still succeed?
    """
    from gelloforce.episode import IncompleteEpisodeError, load_episode
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    try:
        episode = load_episode(args.episode, load_images=False)
    except (FileNotFoundError, IncompleteEpisodeError, OSError) as exc:
        raise CommandError(str(exc)) from None
    meta = episode.metadata
    task = meta.get("task")
    seed = int(meta.get("seed") or 0)
    rig = build_sim_rig(SimRigConfig(task=task, seed=seed))
    actions = episode.action
    print(
        f"replayed {len(actions)} steps of {args.episode} ({task}, recorded success={meta.get('success')})"
    )
    success: bool | None
    try:
        if args.through_loop:
            success = _replay_through_loop(rig, episode, seed)
        else:
            success = _replay_into_follower(rig, episode)
    finally:
        rig.close()
    if success is not None:
        print(f"replay success: {success}")
    return 0


def _replay_into_follower(rig: SimRig, episode: Episode) -> bool | None:
    import numpy as np

    from gelloforce.control.loop import LoopConfig
    from gelloforce.episode.metadata import rows_rate_hz

    dt = 1.0 / (rows_rate_hz(episode.metadata) or LoopConfig.rate_hz)
    errors = []
    for k, action in enumerate(episode.action):
        rig.follower.command(action[:7], float(action[7]))
        rig.follower.advance(dt)
        errors.append(rig.follower.state().q_rad - episode.follower_qpos[k, :7])
    err = np.abs(np.asarray(errors))
    rms = np.sqrt((err**2).mean(axis=0))
    print("joint tracking error vs the recorded follower (rad):")
    print("  rms " + " ".join(f"{v:.4f}" for v in rms))
    print("  max " + " ".join(f"{v:.4f}" for v in err.max(axis=0)))
    return bool(rig.task.success(rig.follower.model, rig.follower.data)) if rig.task else None


def _recorded_loop(meta: Mapping[str, object]) -> tuple[float, str, float]:
    """(rate, controller, k_f) of the loop an episode was recorded with, as its metadata
    says; the loop's defaults for what it does not say. A recorded k_f of 0 is kept
    (it used to read as "not said" and become the default gain)."""
    from gelloforce.control.loop import LoopConfig
    from gelloforce.episode.metadata import rows_rate_hz

    controller = meta.get("controller")
    k_f = meta.get("k_f")
    return (
        rows_rate_hz(meta) or LoopConfig.rate_hz,
        controller if isinstance(controller, str) and controller else LoopConfig.controller,
        float(k_f)
        if isinstance(k_f, int | float) and not isinstance(k_f, bool)
        else LoopConfig.k_f,
    )


def _replay_through_loop(rig: SimRig, episode: Episode, seed: int) -> bool:
    from gelloforce.sim.demonstrations import make_loop
    from gelloforce.sim.episode_runner import run_episode
    from gelloforce.sim.playback_operator import PlaybackOperator

    if rig.task is None:
        raise CommandError("--through-loop needs an episode recorded in a simulated task")
    meta = episode.metadata
    rate_hz, controller, k_f = _recorded_loop(meta)
    loop = make_loop(rig, controller=controller, k_f=k_f, rate_hz=rate_hz)
    operator = PlaybackOperator(episode.action, max_duration_s=len(episode.action) / rate_hz + 5)
    result = run_episode(rig, loop, operator, seed)
    print(
        f"through the loop ({controller}, k_f {k_f:g}, {rate_hz:g} Hz, as recorded): "
        f"{result.steps} ticks, fault: {result.fault or 'none'}"
    )
    return result.success


def dataset_salvage_cmd(args: argparse.Namespace) -> int:
    from gelloforce.episode.salvage import salvage_folder, salvage_partial

    if Path(args.dir).is_file():  # one .partial: safe while another episode records there
        results = [salvage_partial(args.dir)]
    elif Path(args.dir).is_dir():
        results = salvage_folder(args.dir)
    else:
        raise CommandError(f"{args.dir} is not a directory or a .partial file")
    for result in results:
        print(result.describe())
    if not results:
        print(f"no interrupted recordings under {args.dir}")
    return 1 if any(r.episode is None for r in results) else 0


def dataset_info_cmd(args: argparse.Namespace) -> int:
    from gelloforce.episode import dataset_info

    if not Path(args.dir).is_dir():
        raise CommandError(f"{args.dir} is not a directory")
    info = dataset_info(args.dir, verify=args.verify)
    print(json.dumps(info.to_dict(), indent=2, default=str) if args.json else info.format())
    # Damaged episodes make the command fail, so a script notices before training.
    return 1 if info.damaged_files else 0


def _convert(args: argparse.Namespace, convert: Callable[[], T]) -> T:
    """Run an export/import, turning input and output problems into one-line errors."""
    from gelloforce.episode import IncompleteEpisodeError
    from gelloforce.learning.lerobot_format import LeRobotFormatError

    if not Path(args.data).is_dir():
        raise CommandError(f"--data {args.data} is not a directory")
    try:
        return convert()
    except (FileNotFoundError, FileExistsError, LeRobotFormatError, IncompleteEpisodeError) as exc:
        raise CommandError(str(exc)) from None


def dataset_export_cmd(args: argparse.Namespace) -> int:
    from gelloforce.learning.lerobot_format import export_lerobot

    summary = _convert(
        args,
        lambda: export_lerobot(
            args.data, args.out, overwrite=args.overwrite, pix_fmt=args.pix_fmt, crf=args.crf
        ),
    )
    cameras = ", ".join(summary.cameras) or "none"
    print(
        f"exported {summary.episodes} episodes ({summary.frames} frames at {summary.fps} Hz, "
        f"cameras: {cameras}) as LeRobot v3.0 to {summary.out}"
    )
    print("tasks: " + "; ".join(summary.tasks))
    return 0


def dataset_import_cmd(args: argparse.Namespace) -> int:
    from gelloforce.learning.lerobot_format import import_lerobot

    summary = _convert(args, lambda: import_lerobot(args.data, args.out, overwrite=args.overwrite))
    cameras = ", ".join(summary.cameras) or "none"
    print(
        f"imported {summary.episodes} episodes ({summary.frames} frames, cameras: {cameras}) "
        f"to {summary.out}"
    )
    if not summary.effort:
        print(
            "no observation.effort in the dataset: torques are zero, train position-only "
            "(gelloforce train --inputs position)"
        )
    return 0


def _recipe_default(name: str) -> object:
    """The default of one :class:`~gelloforce.sim.demonstration_settings.DemonstrationSettings`
    field, which the experiment's recording stage fills too: written once, there."""
    from dataclasses import MISSING, fields

    from gelloforce.sim.demonstration_settings import DemonstrationSettings

    field = next(f for f in fields(DemonstrationSettings) if f.name == name)
    assert field.default is not MISSING, name
    return field.default


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gelloforce.control.cameras import DEFAULT_CAMERA_HW, DEFAULT_CAMERA_SPEC
    from gelloforce.control.clock import CLOCKS

    p = sub.add_parser(
        "record",
        help="record demonstrations (scripted expert or a person) at 50 Hz with force",
        epilog=RECORD_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--task", required=True)
    recipe = _recipe_default
    p.add_argument("--episodes", type=int, default=recipe("episodes"), help="(default %(default)s)")
    p.add_argument("--operator", choices=["scripted", "human"], default="scripted")
    add_loop_arguments(p)
    p.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default=recipe("clock"),
        help="scripted only (default %(default)s)",
    )
    p.add_argument(
        "--cameras",
        help=f"e.g. {DEFAULT_CAMERA_SPEC} (a bare name: {DEFAULT_CAMERA_HW[0]}x"
        f"{DEFAULT_CAMERA_HW[1]}; default: none)",
    )
    p.add_argument(
        "--seed-start", type=int, default=recipe("seed_start"), help="(default %(default)s)"
    )
    p.add_argument(
        "--dart",
        type=float,
        default=recipe("dart_fraction"),
        metavar="FRACTION",
        help="scripted: share of episodes with DART noise in free-space phases, labels clean "
        "(default %(default)s)",
    )
    p.add_argument(
        "--expert-variation",
        action="store_true",
        help="scripted: operator-like random speed, pauses and missed first grasps",
    )
    p.add_argument(
        "--miss-fraction",
        type=float,
        metavar="FRACTION",
        help="scripted: episodes whose first grasp is missed on purpose and recovered "
        "(default: the expert's own, 0; 0.15 with --expert-variation)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="scripted: episodes recorded at once, one process each (default: CPU count)",
    )
    p.add_argument("--out", required=True, help="dataset directory")
    p.add_argument("--leader-port", help="real GELLO (human operator)")
    add_baud_argument(p, what="GELLO bus speed (real GELLO)")
    p.add_argument("--calibration", help="GELLO calibration file (real GELLO)")
    add_follower_argument(p)
    p.add_argument("--robot", help="robot address (real rig)")
    p.add_argument("--camera-source", help=CAMERA_SOURCE_HELP)
    add_realtime_arguments(p)
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--yes", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=record)

    p = sub.add_parser(
        "replay",
        help="play an episode's actions back through the simulated follower; report tracking error",
        epilog="examples:\n  gelloforce replay data/nut/episode_0.hdf5\n"
        "  gelloforce replay --through-loop data/nut/episode_0.hdf5\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("episode")
    p.add_argument(
        "--through-loop",
        action="store_true",
        help="send the actions as the operator's hand targets through GELLO, the bus and "
        "the FP loop (the path a policy's outputs take in `gelloforce eval`)",
    )
    p.set_defaults(func=replay)

    p = sub.add_parser(
        "dataset",
        help="inspect a dataset of episodes; export it to / import it from LeRobot v3",
        epilog="examples:\n  gelloforce dataset info data/nut\n"
        "  gelloforce dataset export --format lerobot --data data/nut --out data/nut_lerobot\n"
        "  gelloforce dataset import --format lerobot --data data/nut_lerobot --out data/nut2\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    dsub = p.add_subparsers(dest="dataset_command", metavar="ACTION")
    info = dsub.add_parser("info", help="summarise a dataset directory")
    info.add_argument("dir")
    info.add_argument("--json", action="store_true")
    info.add_argument(
        "--verify",
        action="store_true",
        help="read every episode in full and check its checksums (exit 1 if any is damaged)",
    )
    info.set_defaults(func=dataset_info_cmd)
    salvage = dsub.add_parser(
        "salvage",
        help="keep the flushed steps of recordings whose process was killed or whose disk "
        "filled (*.hdf5.partial -> episodes marked interrupted) and publish complete episodes "
        "whose rename failed; on a folder, run it when nothing records there",
    )
    salvage.add_argument("dir", help="a dataset folder, or one .partial file in it")
    salvage.set_defaults(func=dataset_salvage_cmd)

    from gelloforce.learning.lerobot_format.schema import DEFAULT_CRF, DEFAULT_PIX_FMT, PIX_FMTS

    export = dsub.add_parser(
        "export",
        help="write the episodes as a LeRobotDataset v3.0 (parquet + MP4 videos)",
        epilog="example:\n  gelloforce dataset export --format lerobot --data data/nut "
        "--out data/nut_lerobot\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    export.add_argument("--format", choices=["lerobot"], required=True)
    export.add_argument("--data", required=True, help="directory of episode_*.hdf5 files")
    export.add_argument("--out", required=True, help="new LeRobot dataset directory")
    export.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    export.add_argument(
        "--pix-fmt",
        choices=PIX_FMTS,
        default=DEFAULT_PIX_FMT,
        help="H.264 pixel format (yuv444p keeps full colour resolution)",
    )
    export.add_argument(
        "--crf", type=int, default=DEFAULT_CRF, help="H.264 quality, 0 = lossless (default 18)"
    )
    export.set_defaults(func=dataset_export_cmd)

    imp = dsub.add_parser(
        "import",
        help="turn a LeRobotDataset v3.0 into episodes `gelloforce train` reads",
        epilog="example:\n  gelloforce dataset import --format lerobot --data data/nut_lerobot "
        "--out data/nut_back\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    imp.add_argument("--format", choices=["lerobot"], required=True)
    imp.add_argument("--data", required=True, help="LeRobot v3.0 dataset directory")
    imp.add_argument("--out", required=True, help="new directory for the episode_*.hdf5 files")
    imp.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    imp.set_defaults(func=dataset_import_cmd)
