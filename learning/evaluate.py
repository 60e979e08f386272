"""Policy rollouts in the simulated task, through the same loop as teleoperation.

Each tick the policy sees what the recorded data contained (the follower's joints +
gripper as its state, or the leader's for policies trained that way, camera images, the
follower's ``tau_ext`` as effort) and outputs leader joint targets. Two rollout modes
say where those targets go:

* ``leader`` (the default, the paper's deployment): the targets replace the leader in
  the 50 Hz loop (:mod:`learning.sim_rollout`); no simulated hand, no virtual GELLO,
  no feedback torque anywhere. The labels are the leader's positions, so the follower
  is commanded exactly what the policy was taught to output.
* ``operator_hand``: the targets move the simulated operator's hand, which moves the
  virtual GELLO, whose joints the loop reads (:class:`PolicyOperator`): the bus and the
  FP feedback stay in the loop, and in contact the feedback shifts the executed command
  again. Kept for comparison with earlier results, which used it.

Success follows ACT's evaluation: the task's success check holding at any point,
confirmed after a short settle while the policy keeps acting.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NotRequired, TypedDict

import numpy as np

from gelloforce.control.feedback.gain_limits import DEFAULT_K_F
from gelloforce.learning.act.ensembling import ACT_ENSEMBLE_DECAY
from gelloforce.learning.policy_choice import DEFAULT_POLICY
from gelloforce.learning.rollout_modes import (
    DEFAULT_ROLLOUT_BATCH,
    DEFAULT_ROLLOUT_SECONDS,
    DEFAULT_ROLLOUTS,
)
from gelloforce.learning.sim_rollout import (
    ROLLOUT_MODES,
    LeaderRollout,
    leader_place_loop,
    run_leader_rollouts,
)
from gelloforce.sim.episode_runner import EpisodeResult, OperatorAction, run_episode

if TYPE_CHECKING:
    from collections.abc import Callable

    from gelloforce.control.loop import LoopSample
    from gelloforce.learning.act.config import ACTConfig
    from gelloforce.learning.policy import ACTPolicy
    from gelloforce.learning.progress import ProgressBar, ProgressLog
    from gelloforce.sim.rig import SimRig

    #: What a rollout's on_tick is called with: this tick's sample and target.
    OnTick = Callable[[LoopSample, np.ndarray], None]

#: Rollout seeds start here so evaluation scenes differ from the demonstrations' (0..24):
#: `gelloforce eval`'s default, the development seeds. Table I rolls out on its own
#: report seeds instead (ExperimentConfig.report_seed_start, learning/seed_ranges.py).
EVAL_SEED_OFFSET = 1000


def trained_rate_hz(run_dir: str | Path) -> float:
    """The loop rate the policy's actions were recorded at, which its rollouts must run
    at (a chunk of 50 steps is one second at 50 Hz, half of one at 100 Hz): as the run
    recorded it, or (runs trained before it did) from its training data's metadata, or,
    with neither, the loop's default, at which every earlier recording ran unless
    ``record --rate-hz`` said otherwise."""
    import warnings

    from gelloforce.control.loop import LoopConfig
    from gelloforce.episode import list_episodes, recorded_rate_hz

    config = json.loads((Path(run_dir) / "config.json").read_text())
    rate = config.get("rate_hz")
    if isinstance(rate, int | float) and rate > 0:
        return float(rate)
    data_dir = config.get("train", {}).get("data_dir") or config.get("data_dir")
    episodes = list_episodes(data_dir) if data_dir and Path(data_dir).is_dir() else []
    rate = recorded_rate_hz(episodes[:1]) if episodes else None
    if rate is None:
        rate = LoopConfig.rate_hz
        warnings.warn(
            f"{run_dir} does not say the rate of its training data; rolling out at the "
            f"loop's default {rate:g} Hz",
            stacklevel=2,
        )
    return float(rate)


def camera_sizes(run_dir: str | Path) -> dict[str, tuple[int, int]]:
    """Camera name -> (H, W) the policy was trained on: as the run recorded them, or
    (runs trained before they did) from its training data."""
    from gelloforce.episode import list_episodes, load_episode

    config = json.loads((Path(run_dir) / "config.json").read_text())
    if "cameras" in config:
        return {name: (int(hw[0]), int(hw[1])) for name, hw in config["cameras"].items()}
    data_dir = config.get("train", {}).get("data_dir") or config.get("data_dir")
    episodes = list_episodes(data_dir) if data_dir and Path(data_dir).is_dir() else []
    if not episodes:
        raise FileNotFoundError(
            f"training data of {run_dir} not found ({data_dir}); cannot tell the camera sizes"
        )
    cameras = load_episode(episodes[0], load_images=False).metadata.get("cameras", {})
    return {name: (int(hw[0]), int(hw[1])) for name, hw in cameras.items()}


#: MuJoCo's own default ``offsamples``: what recordings made before they stored the value
#: (``render_offsamples``, sim.panda_scene.OFFSCREEN_SAMPLES) were rendered with.
LEGACY_OFFSAMPLES = 4


def training_offsamples(run_dir: str | Path) -> int | None:
    """The anti-aliasing the policy's training images were rendered with (from its
    training data's first episode), None when the data is not on this machine (then the
    scene's own setting is used)."""
    from gelloforce.episode import list_episodes, load_episode

    config = json.loads((Path(run_dir) / "config.json").read_text())
    data_dir = config.get("train", {}).get("data_dir") or config.get("data_dir")
    episodes = list_episodes(data_dir) if data_dir and Path(data_dir).is_dir() else []
    if not episodes:
        return None
    metadata = load_episode(episodes[0], load_images=False).metadata
    return int(metadata.get("render_offsamples", LEGACY_OFFSAMPLES))


def loop_state(sample: LoopSample, config: ACTConfig) -> np.ndarray:
    """This tick's model state, from the same source the policy was trained on."""
    if config.state_source == "follower":
        return np.append(sample.q_follower, sample.gripper_follower)
    return np.append(sample.q_leader, sample.gripper_leader)


@dataclass
class PolicyOperator:
    """Adapts an :class:`learning.policy.ACTPolicy` to the episode runner's operator."""

    policy: ACTPolicy
    cameras: dict[str, tuple[int, int]]
    max_duration_s: float = 25.0
    frames: list[np.ndarray] | None = None
    video_camera: str = "scene"

    def reset(self, rig: SimRig, seed: int) -> None:
        self.policy.reset()

    def act(self, sample: LoopSample, rig: SimRig) -> OperatorAction:
        images = {name: rig.render(name, hw[1], hw[0]) for name, hw in self.cameras.items()}
        if self.frames is not None:
            frame = images.get(self.video_camera)
            self.frames.append(
                frame if frame is not None else rig.render(self.video_camera, 320, 240)
            )
        env_state = None
        if self.policy.config.env_state_dim:
            env_state = rig.task.env_state(rig.follower.model, rig.follower.data)
        action = self.policy.act(
            loop_state(sample, self.policy.config), images, sample.tau_ext, env_state
        )
        # Done by the criterion the episode is judged by, the policy's own trigger
        # included: a nut seated on the peg but still held is not done yet (stopping
        # there left 0.5 s to let go, and policies that would have released failed).
        done = bool(
            rig.task.success(
                rig.follower.model, rig.follower.data, gripper_open=bool(action[7] < 0.5)
            )
        )
        return OperatorAction(
            q_hand_rad=action[:7], gripper=float(action[7]), done=done, phase="policy"
        )


class EvaluationRecord(TypedDict):
    """:meth:`EvaluationResult.to_dict`: an evaluation as JSON."""

    run_dir: str
    task: str
    success_rate: float
    rollouts: list[dict[str, object]]


class StoredEvaluation(EvaluationRecord):
    """An evaluation as ``eval/<leg>.json`` of an experiment holds it, with the policy
    that was rolled out (``last``, ``best`` or ``step<N>``)."""

    policy: str
    timings_s: NotRequired[dict[str, float]]
    """Seconds of the leg's selection and report rollouts (``learning.stage_times``);
    absent from evaluations stored before they were kept."""


@dataclass
class EvaluationResult:
    run_dir: str
    task: str
    #: Each rollout's outcome: the EpisodeResult's fields, ``rollout_mode``, ``video``.
    rollouts: list[dict[str, object]] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return float(np.mean([bool(r["success"]) for r in self.rollouts])) if self.rollouts else 0.0

    def to_dict(self) -> EvaluationRecord:
        return {
            "run_dir": self.run_dir,
            "task": self.task,
            "success_rate": self.success_rate,
            "rollouts": self.rollouts,
        }


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float = 25.0) -> Path:
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames[:: max(1, round(50 / fps))]]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path


class _TickProgress:
    """Control ticks across all rollouts: the tick bar, and ``progress.jsonl`` once a second.

    The total is every rollout's time limit; a rollout that succeeds early counts as its
    whole limit when it ends, so the ETA only ever gets shorter. Rollouts that run side
    by side (``batch`` > 1) each count their own ticks.
    """

    def __init__(
        self, total_ticks: int, ticks_per_rollout: int, log: ProgressLog | None, bar: ProgressBar
    ) -> None:
        self.rollouts = total_ticks // max(ticks_per_rollout, 1)
        self.total_ticks = total_ticks
        self.ticks_per_rollout = ticks_per_rollout
        self.log = log
        self.bar = bar
        self.done = 0
        self.rollout = 0
        self._counted: dict[int, int] = {}
        self._wall0 = time.monotonic()

    def start_rollout(self, index: int) -> None:
        self.rollout = index
        self._counted[index] = 0

    def ticker(self, index: int) -> Callable[[LoopSample, object], None]:
        """The on_tick of rollout ``index``: one engaged tick."""

        def on_tick(_sample: LoopSample, _target: object) -> None:
            if self._counted[index] >= self.ticks_per_rollout:
                return  # the settling ticks after the operator is done
            self._counted[index] += 1
            self.done += 1
            self.bar.update(1)
            if self.done % 50 == 0:  # about once a simulated second
                self._write("rollout")

        return on_tick

    def end_rollout(self, index: int, **fields: object) -> None:
        rest = self.ticks_per_rollout - self._counted.pop(index, 0)
        self.done += rest
        self.bar.update(rest)
        self.rollout = index
        self._write("rollout_end", **fields)

    def _write(self, event: str, **fields: object) -> None:
        if self.log is None:
            return
        rate = self.done / max(time.monotonic() - self._wall0, 1e-9)
        self.log.write(
            event,
            step=self.done,
            total_steps=self.total_ticks,
            rollout=self.rollout,
            rollouts=self.rollouts,
            eta_s=(self.total_ticks - self.done) / rate,
            **fields,
        )


def _filming(
    on_tick: OnTick, rig: SimRig, frames: list[np.ndarray], camera: str = "scene"
) -> OnTick:
    """An on_tick that also keeps each tick's frame of ``camera`` for the rollout's GIF."""

    def filmed(sample: LoopSample, target: np.ndarray) -> None:
        frames.append(rig.render(camera, 320, 240))
        on_tick(sample, target)

    return filmed


def evaluate(
    run_dir: str | Path,
    task: str,
    rollouts: int = DEFAULT_ROLLOUTS,
    controller: str = "fp",
    k_f: float = DEFAULT_K_F,
    seed_offset: int = EVAL_SEED_OFFSET,
    execution: str = "temporal_ensembling",
    video_path: str | Path | None = None,
    progress: bool = True,
    max_duration_s: float = DEFAULT_ROLLOUT_SECONDS,
    ensemble_decay: float = ACT_ENSEMBLE_DECAY,
    query_period: int | None = None,
    which: str = DEFAULT_POLICY,
    progress_dir: str | Path | None = None,
    precision: str | None = None,
    rollout_mode: str = "leader",
    batch: int | None = None,
    device: str = "cpu",
    latency_ticks: int | None = None,
) -> EvaluationResult:
    """Roll the policy out ``rollouts`` times on held-out seeds; returns per-rollout outcomes.

    ``rollout_mode`` (module docstring): ``leader`` puts the policy in the leader's place
    (``controller`` and ``k_f`` then do nothing: no feedback law runs), ``operator_hand``
    on the simulated hand with ``controller`` and ``k_f`` as in teleoperation.
    ``batch``: rollouts side by side with batched queries (leader mode only; default
    :data:`~learning.rollout_modes.DEFAULT_ROLLOUT_BATCH` there, 1 on the hand).
    ``device``: where the policy runs (``cpu``, ``cuda``).
    ``latency_ticks`` (leader mode): None queries inside the tick, as Table I's rollouts
    did; n uses each chunk n ticks after its observation, the lag a robot meets when its
    queries take n ticks on a thread of their own (``eval --robot --policy-query
    thread``), so what that lag costs can be measured here, reproducibly.

    Progress moves with the control ticks, not only per rollout (one rollout can take
    minutes on a CPU): a tick bar under the rollout bar, and with ``progress_dir`` a
    ``progress.jsonl`` there (step = ticks so far, total_steps = the time limit of every
    rollout, eta_s), which the web app's jobs page shows.
    """
    from tqdm import tqdm

    from gelloforce.control.loop import LoopConfig, TeleopLoop
    from gelloforce.learning.policy import ACTPolicy, PolicySlot
    from gelloforce.learning.progress import ProgressLog
    from gelloforce.sim.rig import SimRigConfig, build_sim_rig

    if rollouts < 1:
        raise ValueError("rollouts must be >= 1")
    if rollout_mode not in ROLLOUT_MODES:
        raise ValueError(f"rollout_mode must be one of {ROLLOUT_MODES}, got {rollout_mode!r}")
    policy = ACTPolicy.load(
        run_dir,
        which=which,
        device=device,
        execution=execution,
        ensemble_decay=ensemble_decay,
        query_period=query_period,
        precision=precision,
    )
    cameras = (
        {name: hw for name, hw in camera_sizes(run_dir).items() if name in policy.camera_names}
        if policy.camera_names
        else {}
    )
    if batch is None:  # side by side where the mode allows it
        batch = DEFAULT_ROLLOUT_BATCH if rollout_mode == "leader" else 1
    if batch < 1:
        raise ValueError("batch must be >= 1")
    if batch > 1 and rollout_mode != "leader":
        raise ValueError("batch > 1 needs rollout_mode 'leader' (the hand mode runs one rig)")
    if latency_ticks is not None and rollout_mode != "leader":
        raise ValueError("latency_ticks needs rollout_mode 'leader' (the policy as the leader)")
    batch = min(batch, rollouts)
    rate_hz = trained_rate_hz(run_dir)
    ticks_per_rollout = max(1, int(max_duration_s * rate_hz))
    result = EvaluationResult(run_dir=str(run_dir), task=task)
    bar = tqdm(
        total=rollouts,
        desc=f"eval {Path(run_dir).name} on {task}",
        unit="rollout",
        disable=not progress,
    )
    ticks = tqdm(
        total=rollouts * ticks_per_rollout,
        desc="ticks (a success counts its whole limit)",
        unit="tick",
        leave=False,
        position=1,
        disable=not progress,
    )
    log = ProgressLog(Path(progress_dir)) if progress_dir is not None else None
    counter = _TickProgress(rollouts * ticks_per_rollout, ticks_per_rollout, log, ticks)
    rigs = [build_sim_rig(SimRigConfig(task=task, seed=seed_offset)) for _ in range(batch)]
    offsamples = training_offsamples(run_dir) if cameras else None
    if offsamples is not None:
        for rig in rigs:  # before the first render makes the cameras' GL buffers
            rig.follower.model.vis.quality.offsamples = offsamples
    outcomes: dict[int, dict[str, object]] = {}
    frames: list[np.ndarray] | None = [] if video_path is not None else None

    def ended(index: int, episode: EpisodeResult, rig: SimRig) -> None:
        outcome = asdict(episode)
        outcome["rollout_mode"] = rollout_mode
        if latency_ticks is not None:
            outcome["query_latency_ticks"] = latency_ticks
        if index == 0 and frames is not None:
            if not frames:  # refused at engage: show the scene
                frames.append(rig.render("scene", 320, 240))
            outcome["video"] = str(save_gif(frames, video_path))  # type: ignore[arg-type]
        outcomes[index] = outcome
        successes = sum(bool(o["success"]) for o in outcomes.values())
        bar.update(1)
        bar.set_postfix(success=f"{successes}/{len(outcomes)}")
        counter.end_rollout(index, success=bool(outcome["success"]), successes=successes)

    seeds = [seed_offset + i for i in range(rollouts)]
    slots: list[tuple[SimRig, TeleopLoop]] = []
    try:
        if rollout_mode == "leader":
            slots = [
                (
                    rig,
                    leader_place_loop(
                        rig,
                        PolicySlot(policy),
                        cameras,
                        rate_hz=rate_hz,
                        latency_ticks=latency_ticks,
                    ),
                )
                for rig in rigs
            ]
            rig_of: dict[int, SimRig] = {}

            def started(index: int, rollout: LeaderRollout) -> None:
                counter.start_rollout(index)
                on_tick: OnTick = counter.ticker(index)
                if index == 0 and frames is not None:
                    on_tick = _filming(on_tick, rollout.rig, frames)
                rollout.on_tick = on_tick
                rig_of[index] = rollout.rig

            run_leader_rollouts(
                policy,
                slots,
                seeds,
                max_duration_s,
                on_start=started,
                on_end=lambda index, episode: ended(index, episode, rig_of[index]),
            )
        else:
            rig = rigs[0]
            settings = LoopConfig(rate_hz=rate_hz, controller=controller, k_f=k_f)
            loop = TeleopLoop.for_rig(rig, settings)
            for index, seed in enumerate(seeds):
                counter.start_rollout(index)
                operator = PolicyOperator(
                    policy,
                    cameras,
                    max_duration_s=max_duration_s,
                    frames=frames if index == 0 else None,
                )
                episode = run_episode(rig, loop, operator, seed, on_tick=counter.ticker(index))
                ended(index, episode, rig)
    finally:
        ticks.close()
        bar.close()
        if log is not None:
            log.close()
        for _, slot_loop in slots:
            slot_loop.leader.disconnect()  # a threaded query's worker, before its rig goes
        for rig in rigs:
            rig.close()
    result.rollouts = [outcomes[i] for i in range(rollouts)]
    return result
