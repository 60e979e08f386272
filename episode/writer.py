"""Crash-safe, bounded-memory writer of one episode file (one HDF5 file per episode).

Why this shape: the recorder runs inside the 50 Hz control loop and may be killed at
any moment (e-stop, crash, power loss). So each step goes straight to chunked,
resizable datasets of ``<name>.hdf5.partial`` (memory stays bounded however long the
episode and however many cameras), and the file only gets its final name by an atomic
``os.replace`` after the data are flushed and fsynced and the ``complete`` attribute
has been written last. A file named ``*.hdf5`` is therefore always complete; anything a
killed recorder leaves behind ends in ``.partial``, which every reader refuses. A
``.partial`` that failed only its publication (the fsync or the rename) is complete and
kept: :mod:`gelloforce.episode.salvage` publishes it as it is.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from gelloforce.episode import layout
from gelloforce.episode.checksum import ATTR_CHECKSUMS, RunningDigests
from gelloforce.episode.metadata import measured_rate_hz, scalar_attrs, to_json, with_defaults
from gelloforce.episode.step import EpisodeStep

#: Free space every episode leaves on its file system at least (see EpisodeWriter).
MIN_FREE_BYTES = 4 * 2**20

log = logging.getLogger(__name__)

#: (dataset path, EpisodeStep attribute, padded to dof from effort_dof?)
_VECTOR_FIELDS: tuple[tuple[str, str, bool], ...] = (
    (layout.QPOS, "qpos", False),
    (layout.QVEL, "qvel", False),
    (layout.EFFORT, "tau_ext_nm", True),
    (layout.ACTION, "action", False),
    (layout.FOLLOWER_QPOS, "follower_qpos", False),
    (layout.FOLLOWER_QVEL, "follower_qvel", False),
    (layout.LEADER_PRESENT_CURRENT, "leader_present_current_ma", False),
    (layout.LEADER_GOAL_CURRENT, "leader_goal_current_ma", False),
    (layout.LEADER_TORQUE, "leader_torque_nm", False),
)
_STATE_DTYPE = np.float32  # what ACT's recorder writes and its loader expects


def fsync_dir(directory: Path) -> None:
    """Make a rename durable: POSIX needs the directory entry itself synced."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class EpisodeNotPublishedError(OSError):
    """``finish`` wrote and closed a complete episode but could not give it its name.

    The file stays as ``<name>.hdf5.partial``, complete (``complete=True``, its digests);
    ``gelloforce dataset salvage`` publishes it as it is. The cause is chained."""


class EpisodeWriter:
    """Write one episode step by step; ``finish`` publishes it, ``discard`` removes it.

    Use as a context manager: an exception inside the block discards the episode, so a
    failed recording leaves nothing behind. Leaving the block without ``finish`` also
    discards (and logs a warning), because an episode without a success label is not a
    usable demonstration. The one exception is a finish that closed the complete file
    and then failed to publish it (:class:`EpisodeNotPublishedError`): that file is
    never deleted (state ``"complete"``).

    Args:
        path_dir: Dataset directory (created if missing).
        episode: Episode index (file ``episode_<i>.hdf5``) or a file stem.
        cameras: Camera name -> (height, width) of its uint8 RGB images.
        dof: Width of qpos/qvel/effort/action (7 joints + 1 gripper = 8).
        metadata: JSON-serialisable facts about the episode: task, controller, k_f,
            rate_hz, seed, calibration, ... (software version and creation time are
            added automatically).
        effort_dof: Entries of ``tau_ext_nm`` per step (default ``dof - 1``: the arm
            joints); stored zero-padded to ``dof``.
        image_compression: Optional h5py filter for images (``"lzf"`` is cheap); the
            default stores them raw, the fastest at 50 Hz.
        growth_rows: Rows added each time the datasets fill up (also the chunk length of
            the low-dimensional datasets).
        checkpoint_rows: Every this many rows the file is flushed and says how many rows
            it holds, so a killed recorder leaves a ``.partial`` whose steps
            :mod:`gelloforce.episode.salvage` can keep (50: one second at 50 Hz).
        block_rows: Rows held in memory and written to HDF5 together (and at every
            checkpoint): see :meth:`_write_pending`.
        reserve_bytes: Free space the episode leaves on its file system. ``append``
            refuses a row with ``OSError(ENOSPC)`` when fewer bytes than this, plus the
            rows not yet flushed and two more, are free: the episode ends while its
            file is whole. At least :data:`MIN_FREE_BYTES`; a recorder asks for more,
            so that the database beside its episodes can still be written.

    Why the writer stops before the disk is full instead of letting a write fail: HDF5
    does not survive a write that finds no space. Its flush fails ("Can't flush cache"),
    later calls say "Slist already enabled?", and the process crashes (SIGSEGV) when
    the file is garbage-collected or at exit, which in the control process would take
    the loop down (seen on a tmpfs, h5py 3 / HDF5 1.14). The free space is read with
    one ``statvfs`` per row (microseconds).

    Every dataset is also held open while the episode is written. HDF5 writes a chunk
    when it leaves the chunk cache; when that happened at the close of a dataset looked
    up for one row (``file[path][i] = ...``), h5py reported a failed write only as an
    "Exception ignored" on stderr, and ``append`` and ``flush`` went on as if the rows
    were stored. Held open, a failure is raised by the write or the flush.
    """

    def __init__(
        self,
        path_dir: str | os.PathLike[str],
        episode: int | str,
        cameras: Mapping[str, tuple[int, int]],
        dof: int,
        metadata: Mapping[str, object],
        *,
        effort_dof: int | None = None,
        image_compression: str | None = None,
        growth_rows: int = 64,
        checkpoint_rows: int = 50,
        reserve_bytes: int = 0,
        block_rows: int = 10,
    ) -> None:
        reserve_bytes = max(int(reserve_bytes), MIN_FREE_BYTES)
        if dof < 1:
            raise ValueError(f"dof must be >= 1, got {dof}")
        effort_dof = dof - 1 if effort_dof is None else effort_dof
        if not 1 <= effort_dof <= dof:
            raise ValueError(f"effort_dof must be in 1..dof={dof}, got {effort_dof}")
        if growth_rows < 1:
            raise ValueError(f"growth_rows must be >= 1, got {growth_rows}")
        self._cameras: dict[str, tuple[int, int]] = {}
        for cam, hw in cameras.items():
            layout.episode_name(cam)  # same character rules as file names
            height, width = (int(v) for v in hw)
            if height < 1 or width < 1:
                raise ValueError(f"camera {cam!r}: image size must be positive, got {hw}")
            self._cameras[cam] = (height, width)
        self.dof = dof
        self.effort_dof = effort_dof
        self._metadata = with_defaults(
            metadata, dof=dof, effort_dof=effort_dof, cameras=self._cameras
        )
        self._growth = growth_rows
        name = layout.episode_name(episode)
        self.directory = Path(path_dir)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.final_path = self.directory / f"{name}{layout.EPISODE_SUFFIX}"
        self.partial_path = self.directory / f"{name}{layout.PARTIAL_SUFFIX}"
        for suffix in layout.EPISODE_SUFFIXES:  # a legacy ``.h5`` of that name counts too
            existing = self.directory / f"{name}{suffix}"
            if existing.exists():
                raise FileExistsError(f"episode {existing} already exists; pick another index")
        if self.partial_path.exists():
            raise FileExistsError(
                f"{self.partial_path} exists (a recording in progress, or left by a killed "
                "recorder); delete it or pick another index"
            )
        self._file: h5py.File | None = h5py.File(self.partial_path, "x")
        self._num_steps = 0
        self._written_rows = 0  # rows in HDF5; the rest are in _pending
        self._pending: dict[str, list[np.ndarray]] = {}  # dataset -> rows since the checkpoint
        self._capacity = 0
        self._last_timestamp_s = -math.inf
        self._has_true_tau: bool | None = None
        self._digests = RunningDigests()  # SHA-256 per dataset, fed as rows are appended
        self._env_state_width: int | None = None  # None: not decided yet, 0: none
        self._state = "open"
        self._checkpoint_rows = max(int(checkpoint_rows), 1)
        self._block_rows = max(int(block_rows), 1)
        self._flushed_rows = 0
        self._reserve_bytes = reserve_bytes
        self._row_bytes = 8 * (dof * (len(_VECTOR_FIELDS) + 2) + 1) + sum(
            3 * h * w for h, w in self._cameras.values()
        )  # an upper bound of one row's data, uncompressed
        self._ds: dict[str, h5py.Dataset] = {}  # every dataset, held open (see above)
        self._create_datasets(image_compression)
        self._file.attrs[layout.ATTR_PARTIAL_METADATA] = to_json(self._metadata)
        self.checkpoint()

    # -- public API -------------------------------------------------------------------

    @property
    def num_steps(self) -> int:
        """Steps appended so far."""
        return self._num_steps

    @property
    def state(self) -> str:
        """``"open"``, ``"finished"``, ``"discarded"``; ``"complete"``: written and closed
        with its ``complete`` marker but not published (its fsync or rename failed); or
        ``"kept"``: ended unfinished by :meth:`keep`. Either ``.partial`` stays for
        :mod:`gelloforce.episode.salvage`."""
        return self._state

    def append(self, step: EpisodeStep | None = None, /, **fields: Any) -> None:
        """Add one tick, given as an :class:`EpisodeStep` or as its fields by keyword."""
        self._require_open()
        if step is None:
            step = EpisodeStep(**fields)
        elif fields:
            raise TypeError("pass either an EpisodeStep or keyword fields, not both")
        rows = self._validated_rows(step)
        images = self._validated_images(step.images)
        self._h5()
        self._require_space()
        for path, row in rows.items():
            self._pending.setdefault(path, []).append(row)
        for cam, image in images.items():
            self._pending.setdefault(f"{layout.IMAGES_GROUP}/{cam}", []).append(image)
        self._pending.setdefault(layout.TIMESTAMP, []).append(
            np.asarray(step.timestamp_s, np.float64)
        )
        self._last_timestamp_s = float(step.timestamp_s)
        self._num_steps += 1
        if self._num_steps - self._flushed_rows >= self._checkpoint_rows:
            self.checkpoint()
        elif self._num_steps - self._written_rows >= self._block_rows:
            self._write_pending()

    def checkpoint(self) -> None:
        """Write the rows held since the last checkpoint, flush, and record the row count
        (no fsync: a killed process's writes are in the page cache; a power loss may
        still lose the last second)."""
        file = self._h5()
        self._write_pending()
        file.attrs[layout.ATTR_ROWS_FLUSHED] = self._num_steps
        file.flush()
        self._flushed_rows = self._num_steps

    def finish(self, success: bool, extra_metadata: Mapping[str, object] | None = None) -> Path:
        """Publish the episode: trim, write metadata, fsync, mark complete, rename.

        Returns:
            The path of the finished ``.hdf5`` file.

        Raises:
            ValueError: no step was recorded (the writer stays open, so the caller can
                still append or discard) or ``extra_metadata`` is invalid.
            EpisodeNotPublishedError: the file was closed complete, then its fsync or
                rename failed or the final name was taken meanwhile; it is kept as
                ``.partial`` (state ``"complete"``), which ``discard`` does not delete.
        """
        self._require_open()
        if self._num_steps == 0:
            raise ValueError("cannot finish an episode with no steps; append or discard")
        file = self._h5()
        self._write_pending()
        metadata = with_defaults(
            {**self._metadata, **(extra_metadata or {})},
            dof=self.dof,
            effort_dof=self.effort_dof,
            cameras=self._cameras,
        )
        timestamps = self._ds[layout.TIMESTAMP]
        metadata["success"] = bool(success)
        metadata["num_steps"] = self._num_steps
        duration_s = float(timestamps[self._num_steps - 1] - timestamps[0])
        metadata["duration_s"] = duration_s
        # The rate the rows really have, from their timestamps: a loop that missed its
        # rate (a busy machine) records fewer rows per second than ``rate_hz`` asked for.
        metadata["measured_rate_hz"] = measured_rate_hz(self._num_steps, duration_s)
        self._resize(self._num_steps)
        for key, value in scalar_attrs(metadata).items():
            file.attrs[key] = value
        metadata_json = to_json(metadata)
        file.attrs[layout.ATTR_METADATA_JSON] = metadata_json
        file.attrs[layout.ATTR_NUM_STEPS] = self._num_steps
        # Digests of every dataset and of the metadata: readers refuse a damaged file.
        file.attrs[ATTR_CHECKSUMS] = self._digests.to_json(metadata_json)
        file.attrs[layout.ATTR_FORMAT_VERSION] = layout.FORMAT_VERSION
        file.flush()
        # The marker goes in only after everything else is on its way to disk.
        file.attrs[layout.ATTR_COMPLETE] = True
        self._close()
        # From here on the file is a complete episode: whatever fails, it is kept.
        self._state = "complete"
        try:
            with open(self.partial_path, "rb+") as raw:
                os.fsync(raw.fileno())
            if self.final_path.exists():  # someone published the same name meanwhile
                raise FileExistsError(f"{self.final_path} appeared while recording")
            os.replace(self.partial_path, self.final_path)
        except Exception as exc:
            then = " once the other file is moved away" if isinstance(exc, FileExistsError) else ""
            raise EpisodeNotPublishedError(
                f"the episode is complete but could not be published ({exc}); kept as "
                f"{self.partial_path}: `gelloforce dataset salvage {self.partial_path}` "
                f"publishes it{then}"
            ) from exc
        self._state = "finished"
        try:
            fsync_dir(self.directory)
        except OSError as exc:  # published; only the rename's durability is in doubt
            log.warning(
                "episode %s published, but its folder's fsync failed: %s", self.final_path, exc
            )
        return self.final_path

    def keep(self, reason: str) -> int:
        """End the episode unfinished and leave its ``.partial`` for salvage.

        For a recording that cannot go on but whose rows are whole, above all one whose
        next row ``append`` refused for want of space: the rows held since the last
        checkpoint are written and flushed when they fit above the reserve (the rule
        ``append`` applies, so after its refusal they do fit unless something else
        took the space meanwhile), with ``reason`` beside them, and the file is closed.
        :mod:`gelloforce.episode.salvage` then makes an episode marked interrupted of it,
        saying ``reason``. Errors are logged, not raised (the caller is ending a failed
        recording already); :meth:`discard` afterwards does nothing. A file left with no
        row (none reached the disk) is deleted, as :meth:`discard` would.

        Returns:
            The rows the file holds for salvage (0: nothing was kept).
        """
        self._require_open()
        unflushed = self._num_steps - self._flushed_rows
        try:
            if self._file is None:  # its close failed (in finish): nothing more is written
                log.warning(
                    "episode %s: closed already, %d rows kept",
                    self.partial_path,
                    self._flushed_rows,
                )
            elif self._free_bytes() >= self._needed_bytes(unflushed):
                self._file.attrs[layout.ATTR_KEPT_REASON] = reason
                self.checkpoint()
            else:
                log.warning(
                    "episode %s: no room to flush its last %d rows; %d are kept",
                    self.partial_path,
                    unflushed,
                    self._flushed_rows,
                )
        except Exception:
            log.exception("episode %s: the last rows could not be flushed", self.partial_path)
        try:
            self._close()
        except Exception:
            log.exception("episode %s: closing its partial file failed", self.partial_path)
        if self._flushed_rows == 0:
            self.partial_path.unlink(missing_ok=True)
            self._state = "discarded"
            return 0
        self._state = "kept"
        return self._flushed_rows

    def discard(self) -> None:
        """Drop the episode and delete its partial file. Safe to call more than once.

        A complete episode whose publication failed (state ``"complete"``) is not
        deleted: it stays as ``.partial`` for :mod:`gelloforce.episode.salvage`; nor is
        one ended by :meth:`keep`."""
        if self._state == "complete":
            log.warning(
                "episode %s is complete; not discarded, kept for `gelloforce dataset salvage`",
                self.partial_path,
            )
            return
        if self._state != "open":
            return
        if self._file is not None:
            with contextlib.suppress(Exception):  # a full disk: the file goes anyway
                self._close()
            self._file = None
        self.partial_path.unlink(missing_ok=True)
        self._state = "discarded"

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._state == "open":
            if exc_type is None:
                log.warning("episode %s left without finish(); discarded", self.final_path.name)
            self.discard()

    # -- internals --------------------------------------------------------------------

    def _free_bytes(self) -> int:
        stat = os.statvfs(self.directory)
        return stat.f_bavail * stat.f_frsize

    def _needed_bytes(self, rows: int) -> int:
        """Free space for ``rows`` more rows on disk, above the reserve."""
        return self._reserve_bytes + rows * self._row_bytes

    def _require_space(self) -> None:
        """Refuse the next row while it could be the one that meets a full disk."""
        needed = self._needed_bytes(self._num_steps - self._flushed_rows + 2)
        free = self._free_bytes()
        if free < needed:
            raise OSError(
                errno.ENOSPC,
                f"No space left for the episode: {free / 2**20:.1f} MiB free, "
                f"{self._reserve_bytes / 2**20:.0f} MiB are kept free",
                str(self.directory),
            )

    def _close(self) -> None:
        """Close the datasets held open, then the file (their last chunks go out here)."""
        datasets, self._ds = self._ds, {}
        file, self._file = self._file, None
        failure: BaseException | None = None
        for dataset in datasets.values():
            try:
                dataset.id.close()
            except Exception as exc:  # a full disk: close the rest all the same
                failure = failure or exc
        if file is not None:
            try:
                file.close()
            except Exception as exc:
                failure = failure or exc
        if failure is not None:
            raise failure

    def _h5(self) -> h5py.File:
        if self._file is None:
            raise RuntimeError(f"episode writer is {self._state}")
        return self._file

    def _require_open(self) -> None:
        if self._state != "open":
            raise RuntimeError(f"episode writer is {self._state}")

    def _create_datasets(self, image_compression: str | None) -> None:
        file = self._h5()
        for path, _attr, _pad in _VECTOR_FIELDS:
            self._ds[path] = file.create_dataset(
                path,
                shape=(0, self.dof),
                maxshape=(None, self.dof),
                chunks=(self._growth, self.dof),
                dtype=_STATE_DTYPE,
            )
        self._ds[layout.TIMESTAMP] = file.create_dataset(
            layout.TIMESTAMP, shape=(0,), maxshape=(None,), chunks=(self._growth,), dtype=np.float64
        )
        file.require_group(layout.IMAGES_GROUP)
        for cam, (height, width) in self._cameras.items():
            self._ds[f"{layout.IMAGES_GROUP}/{cam}"] = file.create_dataset(
                f"{layout.IMAGES_GROUP}/{cam}",
                shape=(0, height, width, 3),
                maxshape=(None, height, width, 3),
                chunks=(1, height, width, 3),  # one frame per chunk: reads of one step stay cheap
                dtype=np.uint8,
                compression=image_compression,
            )

    def _datasets(self) -> list[h5py.Dataset]:
        self._h5()
        return list(self._ds.values())

    def _write_pending(self) -> None:
        """The rows appended since the last write, one slab per dataset.

        Why rows wait in memory for ``block_rows`` (0.2 s at 50 Hz) instead of going to
        HDF5 one by one: each h5py write and digest update is a Python call that holds the
        GIL, and a recorder writes on a thread beside the control loop. Row by row that was
        about a dozen calls per tick, which the loop's thread waited for every time it gave
        the GIL up for MuJoCo or BLAS (in a stepped recording ``mj_step`` took 152 instead
        of 44 us). A slab of 10 rows costs about what one row did; a larger one (50) made
        the real-time tick's p99 wait for its write. Nothing is less safe: rows written
        before were in HDF5's cache until the checkpoint's flush as well, the checkpoint
        writes what is held first, and the digests see the same bytes (SHA-256 is fed the
        rows in order either way)."""
        if not self._pending:
            return
        start = self._written_rows
        count = self._num_steps - start
        while self._capacity < start + count:
            self._grow()
        for path, rows in self._pending.items():
            block = np.stack(rows)
            self._ds[path][start : start + count] = block
            self._digests.update(path, block, block.dtype)
        self._pending = {}
        self._written_rows = start + count

    def _resize(self, rows: int) -> None:
        for dataset in self._datasets():
            dataset.resize(rows, axis=0)
        self._capacity = rows

    def _grow(self) -> None:
        self._resize(self._capacity + self._growth)

    def _vector(self, name: str, value: object, width: int, pad: bool) -> np.ndarray:
        array = np.asarray(value, dtype=np.float64)
        if array.shape != (width,):
            raise ValueError(f"{name}: expected shape ({width},), got {array.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name}: contains NaN or inf: {array}")
        if pad and width < self.dof:
            array = np.concatenate([array, np.zeros(self.dof - width)])
        return array.astype(_STATE_DTYPE)

    def _validated_rows(self, step: EpisodeStep) -> dict[str, np.ndarray]:
        rows: dict[str, np.ndarray] = {}
        for path, attr, pad in _VECTOR_FIELDS:
            width = self.effort_dof if pad else self.dof
            rows[path] = self._vector(attr, getattr(step, attr), width, pad)
        has_true = step.tau_ext_true_nm is not None
        if self._has_true_tau is None:
            self._has_true_tau = has_true
            if has_true:
                self._ds[layout.TAU_EXT_TRUE] = self._h5().create_dataset(
                    layout.TAU_EXT_TRUE,
                    shape=(self._capacity, self.dof),
                    maxshape=(None, self.dof),
                    chunks=(self._growth, self.dof),
                    dtype=_STATE_DTYPE,
                )
        elif has_true != self._has_true_tau:
            raise ValueError("tau_ext_true_nm must be given in every step or in none")
        if has_true:
            rows[layout.TAU_EXT_TRUE] = self._vector(
                "tau_ext_true_nm", step.tau_ext_true_nm, self.effort_dof, True
            )
        env_state = None if step.env_state is None else np.asarray(step.env_state).ravel()
        width = 0 if env_state is None else int(env_state.size)
        if self._env_state_width is None:
            self._env_state_width = width
            if width:
                self._ds[layout.ENV_STATE] = self._h5().create_dataset(
                    layout.ENV_STATE,
                    shape=(self._capacity, width),
                    maxshape=(None, width),
                    chunks=(self._growth, width),
                    dtype=_STATE_DTYPE,
                )
        elif width != self._env_state_width:
            raise ValueError(
                f"env_state must have the same width in every step ({self._env_state_width}),"
                f" got {width}"
            )
        if width:
            rows[layout.ENV_STATE] = self._vector("env_state", env_state, width, False)
        timestamp = float(step.timestamp_s)
        if not math.isfinite(timestamp) or timestamp < self._last_timestamp_s:
            raise ValueError(
                f"timestamp_s must be finite and non-decreasing, got {timestamp} after "
                f"{self._last_timestamp_s}"
            )
        return rows

    def _validated_images(self, images: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if set(images) != set(self._cameras):
            raise ValueError(
                f"images must have exactly the cameras {sorted(self._cameras)}, got {sorted(images)}"
            )
        checked: dict[str, np.ndarray] = {}
        for cam, image in images.items():
            height, width = self._cameras[cam]
            array = np.asarray(image)
            if array.dtype != np.uint8 or array.shape != (height, width, 3):
                raise ValueError(
                    f"camera {cam!r}: expected uint8 ({height}, {width}, 3), got "
                    f"{array.dtype} {array.shape}"
                )
            checked[cam] = array
        return checked
