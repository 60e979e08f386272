"""Deployable ACT policy: load a run, query the model every step, ensemble the chunks.

The rollout code calls :meth:`ACTPolicy.act` once per control tick with raw (not
normalised) leader joints, camera images and tau_ext, and gets raw leader joint
targets back. Normalisation statistics travel inside the policy file, so a policy can
never be deployed with the wrong ones.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from gelloforce.learning import checkpoint as ckpt
from gelloforce.learning.act.config import ACTConfig
from gelloforce.learning.act.ensembling import ACT_ENSEMBLE_DECAY, ActionScheduler, make_scheduler
from gelloforce.learning.act.model import ACTModel
from gelloforce.learning.act.normalization import NormStats
from gelloforce.learning.act.precision import fast_bf16, resolve_precision
from gelloforce.learning.observation import Observation
from gelloforce.learning.policy_choice import DEFAULT_POLICY


class _Scheduled:
    """One control step at a time from chunks: what :class:`ACTPolicy` and
    :class:`PolicySlot` share. The subclass gives ``scheduler`` and ``predict_chunk``."""

    scheduler: ActionScheduler

    def predict_chunk(
        self,
        qpos: np.ndarray,
        images: Mapping[str, np.ndarray],
        effort: np.ndarray | None = None,
        env_state: np.ndarray | None = None,
    ) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget previous chunks: call at the start of every rollout."""
        self.scheduler.reset()

    def needs_query(self) -> bool:
        """Whether the next :meth:`step` needs a chunk first (:meth:`add_chunk`)."""
        return self.scheduler.needs_query()

    def add_chunk(self, chunk: np.ndarray, steps_ago: int = 0) -> None:
        """A chunk predicted from the observation of ``steps_ago`` steps ago (see
        :meth:`learning.act.ensembling.ActionScheduler.add_chunk`)."""
        self.scheduler.add_chunk(chunk, steps_ago)

    def step(self) -> np.ndarray:
        """This control step's targets from the chunks so far; advances one step."""
        return self.scheduler.step()

    def act(
        self,
        qpos: np.ndarray,
        images: Mapping[str, np.ndarray],
        effort: np.ndarray | None = None,
        env_state: np.ndarray | None = None,
    ) -> np.ndarray:
        """Leader joint targets for this control step, (action_dim,).

        Args:
            qpos: leader joints + gripper (rad, fraction), (state_dim,).
            images: camera name -> uint8 (H, W, 3), the cameras of the training data.
            effort: tau_ext (Nm), (effort_dim,) or zero-padded (state_dim,); needed for
                ``position+force`` policies, ignored by ``position`` ones.
            env_state: the task objects' state, for diagnostic policies trained on it.
        """
        if self.scheduler.needs_query():
            self.scheduler.add_chunk(self.predict_chunk(qpos, images, effort, env_state))
        return self.scheduler.step()


class ACTPolicy(_Scheduled):
    """A trained ACT model plus its normalisation and an action scheduler.

    Args:
        model: the network (put in eval mode here).
        stats: normalisation statistics of its training data.
        execution: ``temporal_ensembling`` (query every step, ACT's default at
            deployment), ``receding_horizon`` (query every ``query_period`` steps) or
            ``chunk`` (query every k steps, play the chunk open-loop).
        ensemble_decay: m in ``w_i = exp(-m * i)``, i = 0 the oldest prediction.
        query_period: n of receding horizon (default k // 5).
        precision: ``fp32``, ``bf16`` or ``auto`` (learning/act/precision.py): the
            precision of each model query; ``auto`` is bf16 where the hardware has
            bfloat16 units.
    """

    def __init__(
        self,
        model: ACTModel,
        stats: NormStats,
        *,
        execution: str = "temporal_ensembling",
        ensemble_decay: float = ACT_ENSEMBLE_DECAY,
        query_period: int | None = None,
        precision: str = "fp32",
    ) -> None:
        self.model = model.eval()
        self.execution = execution
        self.ensemble_decay = ensemble_decay
        self.query_period = query_period
        self.scheduler: ActionScheduler = self.new_scheduler()
        self.stats = stats
        self.device = next(model.parameters()).device
        self.precision = resolve_precision(precision, self.device)
        # What each query runs: the model itself in fp32; in bf16 a copy with bf16 weights
        # and channels-last convolutions. Autocast would cast all 51 M weights again at
        # every query (most of a 50 Hz tick at the paper's size); the copy casts once.
        self._runner = model if self.precision == "fp32" else _bf16_inference_copy(model)
        if self.precision == "fp32":
            _channels_last_for_folded_norms(model)
        self._dtype = next(self._runner.parameters()).dtype

    @classmethod
    def load(
        cls,
        run_dir: str | os.PathLike[str],
        *,
        which: str = DEFAULT_POLICY,
        device: str = "cpu",
        execution: str = "temporal_ensembling",
        ensemble_decay: float = ACT_ENSEMBLE_DECAY,
        query_period: int | None = None,
        precision: str | None = None,
    ) -> ACTPolicy:
        """Load one of a training run's policies (``which``: ``last``, ``best`` or
        ``step<N>``, :func:`learning.checkpoint.policy_path`).

        ``precision`` None: the precision the policy was trained at, where this device
        runs it fast (a bf16-trained policy runs in fp32 on hardware without bf16 units).
        """
        payload = ckpt.load(ckpt.policy_path(Path(run_dir), which), device)
        if precision is None:
            trained = payload.get("precision", "fp32")
            precision = "bf16" if trained == "bf16" and fast_bf16(device) else "fp32"
        config = ACTConfig.from_dict(payload["model_config"])
        model = _build_quietly(config)  # the weights come from the file
        model.load_state_dict(payload["model"])
        return cls(
            model.to(device),
            NormStats.from_dict(payload["norm_stats"]),
            execution=execution,
            ensemble_decay=ensemble_decay,
            query_period=query_period,
            precision=precision,
        )

    @property
    def config(self) -> ACTConfig:
        return self.model.config

    @property
    def camera_names(self) -> tuple[str, ...]:
        return self.config.camera_names

    def _env_row(self, env_state: np.ndarray | None) -> np.ndarray:
        cfg = self.config
        if env_state is None:
            raise ValueError("this policy reads the task's env_state: pass env_state")
        env = np.asarray(env_state, dtype=np.float64)
        if env.shape != (cfg.env_state_dim,):
            raise ValueError(f"env_state must be ({cfg.env_state_dim},), got {env.shape}")
        return self.stats.normalize("env_state", env)

    def _inputs(
        self,
        qpos: np.ndarray,
        images: Mapping[str, np.ndarray],
        effort: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """One observation checked and normalised: (qpos, images (N, H, W, 3) uint8 or
        None without cameras, effort or None)."""
        cfg = self.config
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.shape != (cfg.state_dim,):
            raise ValueError(f"qpos must be ({cfg.state_dim},), got {qpos.shape}")
        missing = set(cfg.camera_names) - set(images)
        if missing:
            raise ValueError(f"missing camera images {sorted(missing)}")
        views = []
        for cam in cfg.camera_names:
            image = np.asarray(images[cam])
            if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                raise ValueError(
                    f"camera {cam!r}: expected uint8 (H, W, 3), got {image.dtype} {image.shape}"
                )
            views.append(image)
        effort_norm = None
        if cfg.uses_force:
            if effort is None:
                raise ValueError("this policy uses position+force: pass effort (tau_ext, Nm)")
            effort = np.asarray(effort, dtype=np.float64)
            if effort.shape not in ((cfg.effort_dim,), (cfg.state_dim,)):
                raise ValueError(
                    f"effort must be ({cfg.effort_dim},) or padded ({cfg.state_dim},), "
                    f"got {effort.shape}"
                )
            effort_norm = self.stats.normalize("effort", effort[: cfg.effort_dim])
        return (
            self.stats.normalize("qpos", qpos),
            np.stack(views) if views else None,
            effort_norm,
        )

    def _tensor(self, rows: list[np.ndarray]) -> torch.Tensor:
        return torch.tensor(np.stack(rows), dtype=torch.float32, device=self.device)

    @torch.inference_mode()
    def predict_chunks(self, observations: Sequence[Observation]) -> list[np.ndarray]:
        """One batched model query for several observations (several rollouts at the same
        tick): the next k leader joint targets of each, (k, action_dim), raw units.

        The same network as :meth:`predict_chunk`, so each chunk equals the one a single
        query would give up to float rounding (the matrix kernels block a batch of one
        differently)."""
        if not observations:
            return []
        parts = [self._inputs(o.qpos, o.images, o.effort) for o in observations]
        qpos_t = self._tensor([p[0] for p in parts])
        if self.config.camera_names:
            views = [p[1] for p in parts if p[1] is not None]  # every one has cameras here
            frames = torch.from_numpy(np.stack(views)).to(self.device)
            images_t = frames.permute(0, 1, 4, 2, 3).float() / 255.0  # (B, N, 3, H, W)
        else:
            images_t = torch.zeros((len(parts), 0, 3, 1, 1), device=self.device)
        efforts = [p[2] for p in parts if p[2] is not None]  # every one uses force, or none
        effort_t = self._tensor(efforts) if self.config.uses_force else None
        env_t = None
        if self.config.env_state_dim:
            env_t = self._tensor([self._env_row(o.env_state) for o in observations])
        if self._dtype != torch.float32:
            qpos_t, images_t = qpos_t.to(self._dtype), images_t.to(self._dtype)
            effort_t = None if effort_t is None else effort_t.to(self._dtype)
            env_t = None if env_t is None else env_t.to(self._dtype)
        out = self._runner(qpos_t, images_t, effort_t, env_state=env_t)
        actions = out.actions.double().cpu().numpy()
        return [self.stats.denormalize("action", chunk) for chunk in actions]

    def predict_chunk(
        self,
        qpos: np.ndarray,
        images: Mapping[str, np.ndarray],
        effort: np.ndarray | None = None,
        env_state: np.ndarray | None = None,
    ) -> np.ndarray:
        """One model query: the next k leader joint targets, (k, action_dim), raw units."""
        return self.predict_chunks([Observation(qpos, images, effort, env_state)])[0]

    def new_scheduler(self) -> ActionScheduler:
        """A fresh, empty action scheduler with this policy's execution settings: one per
        rollout when several share the network (:class:`PolicySlot`)."""
        return make_scheduler(
            self.execution,
            self.config.chunk_size,
            decay=self.ensemble_decay,
            query_period=self.query_period,
        )


class PolicySlot(_Scheduled):
    """One rollout's view of a shared :class:`ACTPolicy`: its own action scheduler (its
    own ensemble), the network and its statistics shared with the other slots.

    Several simulated rollouts run side by side in one process and their queries go to
    the network as one batch (:func:`learning.sim_rollout.run_leader_rollouts`); each
    must still ensemble only its own chunks. A slot offers what
    :class:`learning.policy_leader.PolicyLeader` uses of a policy.
    """

    def __init__(self, policy: ACTPolicy) -> None:
        self.policy = policy
        self.scheduler = policy.new_scheduler()

    @property
    def config(self) -> ACTConfig:
        return self.policy.config

    @property
    def camera_names(self) -> tuple[str, ...]:
        return self.policy.camera_names

    def predict_chunk(
        self,
        qpos: np.ndarray,
        images: Mapping[str, np.ndarray],
        effort: np.ndarray | None = None,
        env_state: np.ndarray | None = None,
    ) -> np.ndarray:
        return self.policy.predict_chunk(qpos, images, effort, env_state)


def _channels_last_for_folded_norms(model: ACTModel) -> None:
    """A frozen-batch-norm backbone (its norms folded into the convolutions) runs its
    queries in channels-last, in place: the same weights and function, in the layout
    oneDNN's float32 convolutions are fastest in: with the fold, 0.92x (0.83-0.99) of the
    unfolded query's latency at the paper's size on the AVX2 EPYC, interleaved in one
    process (``benchmarks/frozen_bn_fold.py``, docs/benchmarks.md). A GroupNorm backbone
    is left as it is: there it was measured no faster (0.99-1.03x in training at 24x32)."""
    backbone = model.backbone
    if backbone is not None and backbone.norm == "frozen_bn":
        backbone.to(memory_format=torch.channels_last)


def _bf16_inference_copy(model: ACTModel) -> ACTModel:
    """An eval-mode copy of ``model`` in bfloat16 with channels-last convolutions (oneDNN's
    and cuDNN's fast layout for bf16), for queries only: the trained weights stay as
    they are. At the paper's size on an AMX CPU: about 40 ms per query against 110 ms in
    float32 (docs/benchmarks.md), outputs within about 1 % of the float32 ones."""
    import copy

    fast = copy.deepcopy(model).eval().to(torch.bfloat16)
    if fast.backbone is not None:
        fast.backbone.to(memory_format=torch.channels_last)
    for parameter in fast.parameters():
        parameter.requires_grad_(False)
    return fast


def _build_quietly(config: ACTConfig) -> ACTModel:
    """Build the network for loading a state dict: no ImageNet look-up, no warning."""
    import logging

    backbone_log = logging.getLogger("gelloforce.learning.act.backbone")
    previous = backbone_log.level
    backbone_log.setLevel(logging.ERROR)
    try:
        return ACTModel(config.replace(pretrained_backbone_path=None))
    finally:
        backbone_log.setLevel(previous)
