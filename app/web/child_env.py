"""The environment a child of the web process gets: what it needs to run, no secrets.

The control process and the jobs used to inherit ``os.environ`` whole, which copied
``GELLOFORCE_ADMIN_PASSWORD`` (and any other secret the server was started with) into
every child and into ``/proc/<pid>/environ`` of long-running jobs. Children now get an
allow-list: locale, paths, the rendering and threading switches the simulation and
PyTorch read. Nothing prefixed ``GELLOFORCE_``. Children run ``python -m
gelloforce.app.cli`` with the server's interpreter, which has gelloforce installed, so
no PYTHONPATH is patched in (one set by the caller passes through).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

#: Variables passed through by name.
ALLOWED = frozenset(
    {
        "PATH", "HOME", "USER", "LOGNAME", "SHELL", "LANG", "LANGUAGE", "TZ", "TERM",
        "TMPDIR", "VIRTUAL_ENV", "PYTHONHASHSEED", "PYTHONWARNINGS",
        "MUJOCO_GL", "PYOPENGL_PLATFORM", "EGL_PLATFORM", "DISPLAY", "XDG_RUNTIME_DIR",
        "LP_NUM_THREADS",
        "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
        "CUDA_VISIBLE_DEVICES", "CUBLAS_WORKSPACE_CONFIG", "TORCH_HOME", "XDG_CACHE_HOME",
        "RAY_ADDRESS",
    }
)  # fmt: skip
#: Variables passed through by prefix (locale categories, CUDA/NVIDIA driver switches).
ALLOWED_PREFIXES = ("LC_", "CUDA_", "NVIDIA_")


def child_env(source: Mapping[str, str] | None = None, **extra: str) -> dict[str, str]:
    """An allow-listed copy of ``source`` (default ``os.environ``) plus ``extra``."""
    source = os.environ if source is None else source
    env = {
        k: v
        for k, v in source.items()
        if (k in ALLOWED or k.startswith(ALLOWED_PREFIXES)) and not k.startswith("GELLOFORCE_")
    }
    if source.get("PYTHONPATH"):
        env["PYTHONPATH"] = source["PYTHONPATH"]
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env
