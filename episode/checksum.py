"""Content checksums of an episode: a SHA-256 per dataset and of the metadata, verified on read.

HDF5 itself checks nothing by default: after random bit flips or 4 KB XOR-ed into the
images, ``h5py`` returned the damaged numbers as if they were data (or, where the flip
hit the file's structure, a traceback from deep inside h5py). The writer now hashes
every row as it appends it (no second pass over the file at the end of a recording,
which runs in the control loop) and stores the digests in one root attribute;
:func:`verify` recomputes them, streaming large datasets in blocks, and reports the
first dataset that does not match. Episodes written before this have no digests and
read as before (``has_checksums`` is False), so existing datasets keep working.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import TYPE_CHECKING

import h5py
import numpy as np

if TYPE_CHECKING:
    from _hashlib import HASH

#: Root attribute: JSON ``{dataset path: sha256 hex, ..., "@metadata_json": hex}``.
ATTR_CHECKSUMS = "sha256_json"
#: Key of the metadata attribute's digest inside :data:`ATTR_CHECKSUMS`.
METADATA_KEY = "@metadata_json"
#: First episode format version that always carries checksums (``layout.FORMAT_VERSION``).
CHECKSUMS_SINCE_VERSION = 2
#: Rows read at a time when hashing a dataset (bounded memory for long image streams).
_BLOCK_BYTES = 16 * 1024 * 1024


class ChecksumMismatch(ValueError):
    """Stored and recomputed digests differ; ``dataset`` names what is damaged."""

    def __init__(self, dataset: str, reason: str) -> None:
        super().__init__(f"{dataset}: {reason}")
        self.dataset = dataset
        self.reason = reason


class RunningDigests:
    """One SHA-256 per dataset, fed row by row in the order the rows are stored."""

    def __init__(self) -> None:
        self._hashes: dict[str, HASH] = {}

    def update(self, dataset: str, row: np.ndarray, dtype: np.dtype | type) -> None:
        data = np.ascontiguousarray(row, dtype=dtype)
        self._hashes.setdefault(dataset, hashlib.sha256()).update(data.tobytes())

    def to_json(self, metadata_json: str) -> str:
        digests = {name: h.hexdigest() for name, h in sorted(self._hashes.items())}
        digests[METADATA_KEY] = text_digest(metadata_json)
        return json.dumps(digests, sort_keys=True)


def text_digest(text: str | bytes) -> str:
    data = text.encode() if isinstance(text, str) else bytes(text)
    return hashlib.sha256(data).hexdigest()


def dataset_digest(dataset: h5py.Dataset) -> str:
    """SHA-256 of a dataset's stored values, read in bounded blocks along axis 0."""
    digest = hashlib.sha256()
    if dataset.ndim == 0:
        digest.update(np.ascontiguousarray(dataset[()]).tobytes())
        return digest.hexdigest()
    rows = dataset.shape[0]
    row_bytes = max(1, int(np.prod(dataset.shape[1:], dtype=np.int64)) * dataset.dtype.itemsize)
    block = max(1, _BLOCK_BYTES // row_bytes)
    for start in range(0, rows, block):
        part = np.ascontiguousarray(dataset[start : start + block])
        digest.update(part.tobytes())
    return digest.hexdigest()


def has_checksums(file: h5py.File) -> bool:
    return ATTR_CHECKSUMS in file.attrs


def stored_digests(file: h5py.File) -> dict[str, str]:
    try:
        value = file.attrs[ATTR_CHECKSUMS]
        digests = json.loads(value)
    except Exception as exc:  # a damaged attribute is any of several errors
        raise ChecksumMismatch(ATTR_CHECKSUMS, f"checksum attribute unreadable ({exc})") from None
    if not isinstance(digests, dict):
        raise ChecksumMismatch(ATTR_CHECKSUMS, "checksum attribute is not a map")
    return digests


def _all_datasets(file: h5py.File) -> list[str]:
    names: list[str] = []
    file.visititems(
        lambda name, obj: names.append("/" + name) if isinstance(obj, h5py.Dataset) else None
    )
    return names


def verify_structure(
    file: h5py.File, metadata_json: str | bytes, *, required: bool = False
) -> bool:
    """The cheap part of :func:`verify`: the metadata digest and the set of datasets.

    Returns:
        False for an older episode written without checksums, else True.
    """
    if not has_checksums(file):
        if required:
            raise ChecksumMismatch(ATTR_CHECKSUMS, "checksums missing from a format-2 episode")
        return False
    digests = stored_digests(file)
    if digests.get(METADATA_KEY) != text_digest(metadata_json):
        raise ChecksumMismatch("metadata", "metadata attribute does not match its checksum")
    present = set(_all_datasets(file))
    for name in sorted(set(digests) - {METADATA_KEY}):
        if name not in present:
            raise ChecksumMismatch(name, "dataset is missing")
    extra = sorted(present - set(digests))
    if extra:
        raise ChecksumMismatch(extra[0], "dataset has no checksum (added after writing?)")
    _check_shapes(file, metadata_json, present)
    return True


def _check_shapes(file: h5py.File, metadata_json: str | bytes, names: set[str]) -> None:
    """Before anything is hashed: every time-indexed dataset has the episode's rows, and
    none claims more bytes than the file could hold. A flipped bit in a dataspace made a
    dataset of 2**40 rows, and hashing it block by block never ended."""
    try:
        rows = int(json.loads(metadata_json)["num_steps"])
    except Exception:  # old metadata without the field: only the size bound applies
        rows = None
    try:
        budget = 64 * os.path.getsize(file.filename) + 2**20
    except (OSError, TypeError):
        budget = None
    for name in sorted(names):
        dataset = file[name]
        if dataset.ndim >= 1 and rows is not None and dataset.shape[0] != rows:
            raise ChecksumMismatch(
                name, f"has {dataset.shape[0]} rows where the episode has {rows}"
            )
        nbytes = int(np.prod(dataset.shape, dtype=np.float64)) * dataset.dtype.itemsize
        if budget is not None and nbytes > budget:
            raise ChecksumMismatch(name, f"claims {nbytes} bytes, more than the file holds")


def verify(
    file: h5py.File,
    metadata_json: str | bytes,
    *,
    skip: tuple[str, ...] = (),
    required: bool = False,
) -> bool:
    """Recompute every digest; raise :class:`ChecksumMismatch` at the first difference.

    Args:
        file: an open episode.
        metadata_json: the stored metadata attribute (its digest is checked too).
        skip: dataset paths not to hash here (a caller that reads them itself).
        required: the file's format version promises checksums (a damaged attribute
            name must not make a new episode pass as an old one).

    Returns:
        False for an older episode written without checksums (nothing to verify), else True.
    """
    if not verify_structure(file, metadata_json, required=required):
        return False
    digests = stored_digests(file)
    for name in sorted(_all_datasets(file)):
        if name in skip:
            continue
        check_dataset(file, name, digests[name])
    return True


def checksums_required(version: object) -> bool:
    """Whether an episode of format ``version`` must carry checksums."""
    return not isinstance(version, int | np.integer) or bool(version >= CHECKSUMS_SINCE_VERSION)


def check_dataset(
    file: h5py.File, name: str, expected: str, values: np.ndarray | None = None
) -> None:
    """Compare one dataset (or its already-read ``values``) with its stored digest."""
    try:
        actual = (
            text_digest(np.ascontiguousarray(values).tobytes())
            if values is not None
            else dataset_digest(file[name])
        )
    except Exception as exc:  # h5py raises OSError, KeyError, ValueError...
        raise ChecksumMismatch(name, f"unreadable ({type(exc).__name__}: {exc})") from None
    if actual != expected:
        raise ChecksumMismatch(name, "data do not match the checksum written with the episode")


def restamp_metadata(file: h5py.File, metadata_json: str) -> None:
    """After a deliberate metadata change (a relabel): store the new metadata's digest.

    The data digests stay as they are, so relabelling cannot hide damage to the data.
    """
    if not has_checksums(file):
        return
    digests = stored_digests(file)
    digests[METADATA_KEY] = text_digest(metadata_json)
    file.attrs[ATTR_CHECKSUMS] = json.dumps(digests, sort_keys=True)
