"""ACT (Action Chunking with Transformers) with optional tau_ext inputs.

Names are resolved lazily so that ``learning.act.config`` (used by the CLI to build its
argument parser) can be imported without importing torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FORCE_MODES": "gelloforce.learning.act.config",
    "INPUTS": "gelloforce.learning.act.config",
    "PRESETS": "gelloforce.learning.act.config",
    "ACTConfig": "gelloforce.learning.act.config",
    "Preset": "gelloforce.learning.act.config",
    "preset": "gelloforce.learning.act.config",
    "ChunkExecutor": "gelloforce.learning.act.ensembling",
    "TemporalEnsembler": "gelloforce.learning.act.ensembling",
    "ensemble_weights": "gelloforce.learning.act.ensembling",
    "ACTModel": "gelloforce.learning.act.model",
    "ACTOutput": "gelloforce.learning.act.model",
    "act_loss": "gelloforce.learning.act.model",
    "NormStats": "gelloforce.learning.act.normalization",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'gelloforce.learning.act' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
