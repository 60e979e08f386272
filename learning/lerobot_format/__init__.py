"""LeRobotDataset v3.0 export and import (``gelloforce dataset export/import --format lerobot``).

Written with pyarrow and PyAV only: LeRobot itself is not a dependency (its dataset code
was read to learn the layout; the test suite loads our exports with it when installed).
The names below load on first use, so ``learning.lerobot_format.schema`` stays cheap to
import (the CLI reads its defaults when it builds its parser).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LeRobotFormatError": "gelloforce.learning.lerobot_format.common",
    "ExportSummary": "gelloforce.learning.lerobot_format.export",
    "export_lerobot": "gelloforce.learning.lerobot_format.export",
    "ImportSummary": "gelloforce.learning.lerobot_format.importer",
    "import_lerobot": "gelloforce.learning.lerobot_format.importer",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
