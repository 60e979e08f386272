"""ACT model configuration: the paper's settings as defaults, plus a CPU-sized preset."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

#: Input sets: ``position`` = leader joints + images; ``position+force`` adds tau_ext.
INPUTS: tuple[str, ...] = ("position", "position+force")
#: How tau_ext enters the model (see docs/learning.md for why ``token`` is the default).
FORCE_MODES: tuple[str, ...] = ("token", "concat")
#: Normalisation layers of the ResNet18 backbone (see ACTConfig.backbone_norm).
BACKBONE_NORMS: tuple[str, ...] = ("auto", "frozen_bn", "group")
#: Whose joints the model reads as its state: the follower's (ACT's convention, and the
#: only state that exists when a policy drives a real robot with no operator at the
#: leader) or the leader's (what the first version of this project trained on).
STATE_SOURCES: tuple[str, ...] = ("follower", "leader")


@dataclass(frozen=True)
class ACTConfig:
    """Shape of the ACT network. Defaults are the paper's settings (chunk 50, beta 50).

    Layer counts: the original ACT code builds 7 decoder layers but returns only the
    first layer's output (``hs[0]`` of the intermediate stack), so effectively 1 is
    used; we build and use exactly ``decoder_layers`` (default 1, the effective count).
    """

    inputs: str = "position+force"
    """One of :data:`INPUTS`."""
    force_mode: str = "token"
    """One of :data:`FORCE_MODES`: its own encoder token, or concatenated to the state."""
    camera_names: tuple[str, ...] = ("top",)
    """Cameras the model reads, in this order (one ResNet18 shared by all views)."""
    state_source: str = "follower"
    """One of :data:`STATE_SOURCES`. With the leader's joints as state, the state is
    (up to the safety clip) the first action of every chunk, so the loss is lowest for a
    model that copies its input; in closed loop such a policy stalls wherever the
    demonstrations paused. The follower lags the leader, so its joints do not give the
    action away, as in ACT, where the state is the puppet arm and the action the master."""
    state_dim: int = 8
    """State width: 7 joints + gripper."""
    action_dim: int = 8
    """Leader joint targets per step."""
    effort_dim: int = 7
    """Measured tau_ext columns fed to the model (the stored gripper padding is dropped)."""
    chunk_size: int = 50
    """k: future actions predicted per query."""
    hidden_dim: int = 512
    dim_feedforward: int = 3200
    num_heads: int = 8
    encoder_layers: int = 4
    decoder_layers: int = 1
    vae_encoder_layers: int = 4
    latent_dim: int = 32
    dropout: float = 0.1
    kl_weight: float = 50.0
    """beta in L1 + beta * KL."""
    backbone_stages: int = 4
    """Residual stages of ResNet18 kept (4 = the full network, fewer = cheaper features)."""
    image_resize_hw: tuple[int, int] | None = None
    """Resize camera images to (H, W) inside the model; None keeps the recorded size."""
    pretrained_backbone_path: str | None = None
    """ImageNet ResNet18 state dict to load; None looks in torchvision's cache only."""
    backbone_norm: str = "auto"
    """One of :data:`BACKBONE_NORMS`. ``frozen_bn`` is DETR/ACT's choice, right for
    ImageNet weights (their statistics are kept). From random weights frozen batch norms
    are identities and the backbone has no trainable normalisation at all; ``group``
    (GroupNorm, batch-independent, so training and deployment compute the same features)
    is the from-scratch choice. ``auto`` resolves when the model is built for training:
    ``frozen_bn`` if ImageNet weights are found, else ``group``; a saved policy records
    the resolved value."""
    env_state_dim: int = 0
    """Width of the task objects' state read as one more encoder token (the diagnostic
    learner: ``SimTask.env_state`` in place of, or beside, images); 0 = not used."""

    def __post_init__(self) -> None:
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {INPUTS}, got {self.inputs!r}")
        if self.state_source not in STATE_SOURCES:
            raise ValueError(
                f"state_source must be one of {STATE_SOURCES}, got {self.state_source!r}"
            )
        if self.force_mode not in FORCE_MODES:
            raise ValueError(f"force_mode must be one of {FORCE_MODES}, got {self.force_mode!r}")
        if not self.camera_names and self.env_state_dim == 0:
            raise ValueError("ACT needs at least one camera (or env_state_dim > 0)")
        if self.backbone_norm not in BACKBONE_NORMS:
            raise ValueError(
                f"backbone_norm must be one of {BACKBONE_NORMS}, got {self.backbone_norm!r}"
            )
        if not isinstance(self.env_state_dim, int) or self.env_state_dim < 0:
            raise ValueError(f"env_state_dim must be an integer >= 0, got {self.env_state_dim}")
        if len(set(self.camera_names)) != len(self.camera_names):
            raise ValueError(f"duplicate camera names: {self.camera_names}")
        positive = (
            "state_dim",
            "action_dim",
            "effort_dim",
            "chunk_size",
            "hidden_dim",
            "dim_feedforward",
            "num_heads",
            "encoder_layers",
            "decoder_layers",
            "vae_encoder_layers",
            "latent_dim",
        )
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.hidden_dim % self.num_heads:
            raise ValueError(
                f"hidden_dim {self.hidden_dim} must be divisible by num_heads {self.num_heads}"
            )
        if self.hidden_dim % 4:
            raise ValueError("hidden_dim must be a multiple of 4 (2-D sine position embedding)")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.kl_weight < 0:
            raise ValueError(f"kl_weight must be >= 0, got {self.kl_weight}")
        if not 1 <= self.backbone_stages <= 4:
            raise ValueError(f"backbone_stages must be in 1..4, got {self.backbone_stages}")
        if self.image_resize_hw is not None and (
            len(self.image_resize_hw) != 2 or min(self.image_resize_hw) < 8
        ):
            raise ValueError(f"image_resize_hw must be (H, W) >= 8, got {self.image_resize_hw}")

    @property
    def uses_force(self) -> bool:
        return self.inputs == "position+force"

    def replace(self, **changes: Any) -> ACTConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ACTConfig:
        data = dict(data)
        # Policies saved before the option existed were trained on the leader's joints.
        data.setdefault("state_source", "leader")
        # ... and before GroupNorm existed, with frozen batch norm.
        data.setdefault("backbone_norm", "frozen_bn")
        data["camera_names"] = tuple(data["camera_names"])
        if data.get("image_resize_hw") is not None:
            data["image_resize_hw"] = tuple(data["image_resize_hw"])
        return cls(**data)


@dataclass(frozen=True)
class Preset:
    """A named model + optimisation setting; training overrides apply to TrainConfig."""

    model: ACTConfig
    train_overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def overrides_for(self, steps: int | None = None) -> dict[str, Any]:
        """The training overrides for a run of ``steps`` (None: the preset's own).

        A warm-up is a share of the run, so it scales with the steps asked for (the
        ``cpu`` preset's 300 of 6000 become 5 of 100), never reaching the run's end."""
        out = dict(self.train_overrides)
        if steps is None:
            return out
        own = out.get("steps")
        out["steps"] = steps
        warmup = out.get("warmup_steps")
        if warmup and own:
            out["warmup_steps"] = min(round(warmup * steps / own), steps - 1)
        return out


#: Registry of presets by name (``--preset``).
PRESETS: dict[str, Preset] = {
    "paper": Preset(
        model=ACTConfig(),
        # ACT's published optimisation: AdamW, lr 1e-5 (backbone 1e-5), batch 8.
        # bf16 autocast where the hardware has bf16 units (~1.9x at 240x320 on AMX).
        train_overrides={
            "lr": 1e-5,
            "lr_backbone": 1e-5,
            "batch_size": 8,
            "steps": 6000,
            "precision": "auto",
        },
        description="hidden 512, feed-forward 3200, chunk 50, beta 50, full ResNet18",
    ),
    "small": Preset(
        model=ACTConfig(
            # The paper's k. With k = 10 (0.2 s) every policy stalled wherever the
            # demonstrations rest (the start, a hesitation, a grasp closing): from a resting
            # state the next 10 actions are "stay". See results/table1_small_cpu/README.md.
            chunk_size=50,
            hidden_dim=64,
            dim_feedforward=256,
            num_heads=4,
            encoder_layers=2,
            decoder_layers=1,
            vae_encoder_layers=2,
            latent_dim=16,
            dropout=0.0,
            kl_weight=10.0,
            backbone_stages=2,
            image_resize_hw=(24, 32),
        ),
        train_overrides={"lr": 1e-3, "lr_backbone": 1e-4, "batch_size": 8, "steps": 300},
        description="CPU-sized: 24x32 images, ResNet18 up to layer2, hidden 64, chunk 50",
    ),
}
#: The from-scratch CPU recipe (docs/learning.md, "The recipe"): the small network made
#: twice as wide (hidden 128, feed-forward 512), a GroupNorm backbone (no ImageNet
#: weights here), one learning rate for all of it (a backbone learning 10x slower only
#: makes sense for pretrained weights), batches of 24, a cosine decay after a short
#: warm-up, and random-shift augmentation. Measured on 100 demonstrations per task
#: (results/cpu_v3_probes): the diagnostic learner went from 12/20 (nut) and 13/20 (door)
#: with hidden 64, batch 8 and a constant rate to 20/20 and 17/20; the image policies
#: from 2/20 and 1/20 to 15/20 and 7/20, in 6000 steps (21 min on one core).
PRESETS["cpu"] = Preset(
    model=PRESETS["small"].model.replace(backbone_norm="auto", hidden_dim=128, dim_feedforward=512),
    train_overrides={
        "lr": 1e-3,
        "lr_backbone": 1e-3,
        "batch_size": 24,
        "steps": 6000,
        "lr_schedule": "cosine",
        "warmup_steps": 300,
        "augment_shift_px": 4,
    },
    description="hidden 128, GroupNorm backbone, one lr with cosine decay, batch 24, "
    "+-4 px shifts, 6000 steps",
)


#: What ``gelloforce train`` and the web app's train form use unless told: the recipe
#: this project trains with where no GPU is (the machines it is developed and tested on,
#: and a lab's laptop); ``paper`` is ACT's own network, for a GPU (hours on a CPU).
DEFAULT_PRESET = "cpu"


def preset(name: str) -> Preset:
    """Look a preset up by name with a clear error."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}") from None
