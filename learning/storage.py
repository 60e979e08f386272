"""An experiment's storage root as a local path or an fsspec URL, with commit-last uploads.

On a cluster every node must reach the experiment's artefacts, so a stage that runs on a
worker works in a node-local scratch folder, then publishes its outputs here. Object
stores have no atomic rename of a folder, so a stage's outputs are made visible the
way that works on every filesystem: all of its files first, then one *commit file* (the
file whose presence the resume checks already test: a run's ``progress.jsonl`` ending in
``done``, an evaluation's JSON, a task's ``recording_summary.json``), itself written to
a temporary name and moved into place. A retried stage that died half-way through an
upload leaves no commit file, so nothing reads its half result and the stage reruns.
"""

from __future__ import annotations

import posixpath
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fsspec import AbstractFileSystem


class StorageError(RuntimeError):
    """The storage root cannot be used (unknown protocol, missing driver, no access)."""


class Storage:
    """Files under one root, read and written through fsspec (``file``, ``s3``, ``gcs``...).

    Paths given to the methods are relative to the root and use ``/``.
    """

    def __init__(self, root: str | Path) -> None:
        try:
            import fsspec
            from fsspec.core import url_to_fs
        except ImportError:  # pragma: no cover - fsspec comes with torch
            raise StorageError("a storage URL needs fsspec: pip install fsspec") from None
        text = str(root)
        if not text.strip():
            raise StorageError("the storage root is empty")
        try:
            fs, path = url_to_fs(text)
        except (ImportError, ValueError) as exc:
            # Unknown protocol, or its driver (s3fs, gcsfs...) is not installed.
            known = ", ".join(sorted(fsspec.available_protocols())[:12])
            raise StorageError(f"cannot open storage {text!r}: {exc} (known: {known}...)") from None
        self.url = text
        self.fs: AbstractFileSystem = fs
        self.root: str = path.rstrip("/") or "/"
        self.is_local = "file" in _protocols(fs)
        """A path on this machine (or a shared filesystem mounted here)."""

    def __repr__(self) -> str:
        return f"Storage({self.url!r})"

    def local_path(self) -> Path:
        """The root as a local folder; only for local storage."""
        if not self.is_local:
            raise StorageError(f"{self.url} is not a local path")
        return Path(self.root)

    def _abs(self, rel: str) -> str:
        return posixpath.join(self.root, rel) if rel else self.root

    def exists(self, rel: str) -> bool:
        return bool(self.fs.exists(self._abs(rel)))

    def read_text(self, rel: str) -> str:
        with self.fs.open(self._abs(rel), "r", encoding="utf-8") as fh:
            return fh.read()

    def write_text(self, rel: str, text: str) -> None:
        """Write one file so that a reader sees the old content or the new, never a part."""
        target = self._abs(rel)
        self.fs.makedirs(posixpath.dirname(target), exist_ok=True)
        tmp = f"{target}.tmp-{uuid.uuid4().hex[:8]}"
        with self.fs.open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        self.fs.mv(tmp, target)

    def pull(self, rel: str, local: Path) -> bool:
        """Copy file or folder ``rel`` to ``local`` (a folder: its contents); False if absent."""
        source = self._abs(rel)
        if not self.fs.exists(source):
            return False
        local.parent.mkdir(parents=True, exist_ok=True)
        if self.fs.isdir(source):
            local.mkdir(parents=True, exist_ok=True)
            for path in self.fs.find(source):
                dest = local / posixpath.relpath(path, source)
                dest.parent.mkdir(parents=True, exist_ok=True)
                self.fs.get_file(path, str(dest))
        else:
            self.fs.get_file(source, str(local))
        return True

    def push(self, local: Path, rel: str, commit: str | None = None) -> None:
        """Publish ``local`` (file or folder) as ``rel``; the folder's ``commit`` file last.

        ``commit`` is a path inside the folder. It is uploaded after every other file, to a
        temporary name first, so its presence means the whole folder is there. A folder
        already at ``rel`` is removed first: without its commit file it is what an attempt
        that died while publishing left, and the new folder must be this attempt's alone.
        """
        target = self._abs(rel)
        if local.is_file():
            self._put_atomic(local, target)
            return
        if not local.is_dir():
            raise FileNotFoundError(f"nothing to publish at {local}")
        files = sorted(p for p in local.rglob("*") if p.is_file())
        last = local / commit if commit else None
        if last is not None and not last.is_file():
            raise FileNotFoundError(f"{local} has no commit file {commit}")
        if self.fs.exists(target):
            self.fs.rm(target, recursive=True)
        for path in files:
            if path == last:
                continue
            dest = posixpath.join(target, path.relative_to(local).as_posix())
            self.fs.makedirs(posixpath.dirname(dest), exist_ok=True)
            self.fs.put_file(str(path), dest)
        if last is not None:
            self._put_atomic(last, posixpath.join(target, commit or ""))

    def _put_atomic(self, local: Path, target: str) -> None:
        self.fs.makedirs(posixpath.dirname(target), exist_ok=True)
        tmp = f"{target}.tmp-{uuid.uuid4().hex[:8]}"
        self.fs.put_file(str(local), tmp)
        self.fs.mv(tmp, target)


def _protocols(fs: AbstractFileSystem) -> tuple[str, ...]:
    protocol = fs.protocol
    return (protocol,) if isinstance(protocol, str) else tuple(protocol)
