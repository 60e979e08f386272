"""Label a finished episode with the outcome a person judged, after it was recorded.

In a user study the trial's recording stops when the experimenter ends the trial, and
only afterwards does the experimenter enter whether it succeeded. That judgement is the
label (the simulator's own success check only exists for simulated tasks), so it is
written into the finished file: ``success`` (attribute and metadata), ``success_labelled``
and the experimenter's notes; the recorder's own verdict is kept as ``success_recorded``.

Crash-safe like the writer: the file is copied, the copy changed and fsynced, then renamed
over the original, so a crash leaves either the old or the new labels, never a half file.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path

import h5py

from gelloforce.episode import layout
from gelloforce.episode.checksum import restamp_metadata
from gelloforce.episode.metadata import scalar_attrs, to_json
from gelloforce.episode.reader import check_complete


def set_outcome(
    path: str | os.PathLike[str], success: bool, extra: Mapping[str, object] | None = None
) -> dict[str, object]:
    """Set a finished episode's ``success`` (and ``extra`` metadata); returns the new metadata.

    Raises:
        IncompleteEpisodeError: ``path`` is not a finished episode.
        ValueError: ``success`` is not a bool.
    """
    if not isinstance(success, bool):
        raise ValueError(f"success must be True or False, got {success!r}")
    path = Path(path)
    tmp = path.with_name(path.name + ".relabel")
    shutil.copyfile(path, tmp)
    try:
        with h5py.File(tmp, "r+") as file:
            check_complete(file, path)
            metadata: dict[str, object] = json.loads(file.attrs[layout.ATTR_METADATA_JSON])
            metadata.setdefault("success_recorded", metadata.get("success"))
            metadata.update(extra or {})
            metadata["success"] = success
            metadata["success_labelled"] = True
            for key, value in scalar_attrs(metadata).items():
                file.attrs[key] = value
            metadata_json = to_json(metadata)
            file.attrs[layout.ATTR_METADATA_JSON] = metadata_json
            restamp_metadata(file, metadata_json)
        with open(tmp, "rb+") as raw:
            os.fsync(raw.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    return metadata
