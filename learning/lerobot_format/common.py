"""Errors, atomic directory output and parquet helpers shared by export and import."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


class LeRobotFormatError(ValueError):
    """The input is not a usable dataset (missing, damaged or of another layout); the
    message is one line naming the file."""


@contextlib.contextmanager
def atomic_directory(out: str | os.PathLike[str], *, overwrite: bool) -> Iterator[Path]:
    """Yield a fresh temporary directory beside ``out``; on success it becomes ``out``.

    Nothing appears at ``out`` unless the block finishes; a failure removes the
    temporary directory. An existing ``out`` is an error unless ``overwrite`` (then it is
    replaced only after the new one is complete).
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} already exists; pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.replace(out, old / out.name)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def check_distinct(data: str | os.PathLike[str], out: str | os.PathLike[str]) -> None:
    """Refuse an output that is, or holds, the input: replacing it would destroy the input."""
    source, target = Path(data).resolve(), Path(out).resolve()
    if source == target or target in source.parents:
        raise LeRobotFormatError(f"--out {out} is or contains the input {data}; pick another")


def read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise LeRobotFormatError(f"{path} is missing: not a LeRobot v3 dataset")
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError) as exc:
        raise LeRobotFormatError(f"{path} is not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise LeRobotFormatError(f"{path} does not hold a JSON object")
    return data


def write_json(data: Mapping[str, object], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=4)
        f.write("\n")


def read_parquet(path: Path, columns: list[str] | None = None) -> pa.Table:
    """A parquet file, or a :class:`LeRobotFormatError` naming it."""
    if not path.is_file():
        raise LeRobotFormatError(f"{path} is missing")
    try:
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException, ValueError) as exc:
        raise LeRobotFormatError(f"{path} is not a readable parquet file ({exc})") from None


def column_array(table: pa.Table, name: str, path: Path) -> np.ndarray:
    """A column as numpy: (N,) for scalars, (N, d) for (fixed-size) lists of numbers."""
    column = table.column(name).combine_chunks()
    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type):
        if column.null_count:
            raise LeRobotFormatError(f"{path}: column {name!r} has missing rows")
        flat = column.flatten().to_numpy(zero_copy_only=False)
        rows = len(column)
        if rows == 0:
            return flat.reshape(0, 0)
        if flat.size % rows:
            raise LeRobotFormatError(f"{path}: column {name!r} has rows of different lengths")
        return flat.reshape(rows, flat.size // rows)
    return column.to_numpy(zero_copy_only=False)
