"""Confine a job's input paths (``data``, ``run``) to the data directory.

A job runs as the server's user, so a ``data`` of ``/etc`` or a symlink out of the data
directory made the training job read whatever that user can read (and show it in the
log). Every path parameter is resolved — ``..`` and symlinks included — and refused
with its field's name unless it lies inside the data directory. The resolved absolute
path is what the job is given, so the job's own working directory does not matter.

A relative path is taken inside the data directory (``episodes/operator``); one that
already names the data directory from the server's working directory
(``data/episodes/operator`` with the default ``./data``) is taken as it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from gelloforce.app.web.jobs.kinds import JobParamsError

#: Parameters of the job kinds that name an input folder.
PATH_PARAMS = ("data", "run")


def confine(value: str, data_dir: Path, field: str) -> str:
    """``value`` resolved inside ``data_dir``; JobParamsError naming ``field`` otherwise."""
    root = data_dir.resolve()
    raw = Path(value).expanduser()
    try:
        if raw.is_absolute():
            path = raw.resolve()
        else:
            from_cwd = raw.resolve()
            path = from_cwd if _inside(from_cwd, root) else (root / raw).resolve()
    except (OSError, RuntimeError, ValueError) as exc:
        raise JobParamsError(f"{field}: cannot resolve {value!r}: {exc}") from None
    if not _inside(path, root):
        raise JobParamsError(
            f"{field}: {value!r} is outside the data directory {root} "
            "(after resolving symlinks); jobs read only from there"
        )
    return str(path)


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def confine_params(params: Mapping[str, object], data_dir: Path) -> dict[str, object]:
    """``params`` with every path parameter resolved and checked."""
    out = dict(params)
    for field in PATH_PARAMS:
        value = out.get(field)
        if isinstance(value, str):
            out[field] = confine(value, data_dir, field)
    return out
