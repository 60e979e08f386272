"""The recorder's writer thread: renders, writes, digests and finishes episodes.

Everything slow about recording happens here, never in the control loop's tick
(:mod:`gelloforce.control.recorder` is the tick's side): opening the episode file,
turning each row's frame snapshot into pixels (:mod:`gelloforce.control.frames`),
appending the row to HDF5 with its digests, and the finish (trim, metadata, fsync,
rename). Jobs arrive in order on one queue, so an episode's rows are written in the
order the tick took them and a new episode opens only after the previous one finished.

A failure here (a camera that stopped, a full disk) ends that episode, never the loop:
the episode is marked failed with the reason and the tick side stops taking rows for it
at the next tick. A camera's failure discards the file; a full disk keeps it: the writer
refused the row that could have met the full disk, so the file is whole, and its rows
stay in the ``.partial`` for ``gelloforce dataset salvage`` (the reason says where).
"""

from __future__ import annotations

import contextlib
import queue
import threading
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict, cast

import numpy as np

from gelloforce.control.frames import FrameSource

#: Free space a recording leaves on the data disk: below it the episode ends at its next
#: checkpoint (once a second), so the database, the TLX answers and the logs beside the
#: episodes can still be written.
RESERVE_BYTES = 16 * 2**20

if TYPE_CHECKING:
    from gelloforce.episode import EpisodeWriter


class EpisodeSaved(TypedDict):
    """What finishing an episode reports (the fields of ``messages.EpisodeWritten``)."""

    path: str
    steps: int
    """Rows written."""
    dropped: int
    """Rows the tick dropped because the writer thread was too far behind."""


class EpisodeGone(TypedDict):
    """What discarding an episode reports."""

    discarded: bool


#: The payload of a ``finish`` job: success, the extra metadata, the caller's future.
_Finish = tuple[bool, dict[str, object], "Future[EpisodeSaved]"]


@dataclass
class EpisodeJob:
    """One episode as both threads see it."""

    out_dir: Path
    index: int | str | None
    cameras: dict[str, tuple[int, int]]
    metadata: dict[str, object]
    opened: Future[Path] = field(default_factory=Future)
    """The published file's path once the writer has opened the episode."""
    failed: str | None = None
    """Set by the writer thread: why the episode was aborted (the tick stops taking)."""
    taken: int = 0
    """Rows the tick handed over (loop thread)."""
    dropped: int = 0
    """Rows the tick could not hand over because the writer was too far behind."""
    written: int = 0
    """Rows the writer has appended (writer thread)."""
    writer: EpisodeWriter | None = None
    """The :class:`gelloforce.episode.EpisodeWriter` (writer thread only)."""


@dataclass(frozen=True)
class Row:
    """One recorded tick: the episode's fields and the snapshot its images come from."""

    fields: dict[str, object]
    snapshot: object


class RecordingWorker:
    """A daemon thread that carries out recording jobs in order.

    ``backlog`` is the number of rows queued and not yet written; the tick side reads
    it to decide whether a row still fits (``max_backlog``).
    """

    def __init__(self, frames: FrameSource | None, max_backlog: int) -> None:
        self.frames = frames
        self.max_backlog = max_backlog
        #: (kind, job, payload): a ``row`` carries a Row, ``finish`` a _Finish, ``discard``
        #: the caller's future, ``open`` and ``close`` nothing.
        self._jobs: queue.SimpleQueue[tuple[str, EpisodeJob | None, object]] = queue.SimpleQueue()
        self._backlog = 0
        self._room = threading.Condition()
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- the tick's side (never blocks unless asked to wait) -----------------------------
    @property
    def backlog(self) -> int:
        return self._backlog

    def submit_open(self, job: EpisodeJob) -> None:
        self._put("open", job, None)

    def offer_row(self, job: EpisodeJob, row: Row, wait: bool) -> bool:
        """Queue ``row``; False (and nothing queued) when the backlog is full and not
        ``wait``. With ``wait`` it blocks until there is room (stepped runs only)."""
        with self._room:
            while self._backlog >= self.max_backlog:
                if not wait or job.failed is not None:
                    return False
                self._room.wait(timeout=1.0)
            self._backlog += 1
        self._put("row", job, row)
        return True

    def submit_finish(
        self, job: EpisodeJob, success: bool, extra: Mapping[str, object]
    ) -> Future[EpisodeSaved]:
        done: Future[EpisodeSaved] = Future()
        self._put("finish", job, (success, dict(extra), done))
        return done

    def submit_keep(self, job: EpisodeJob, reason: str) -> None:
        """End the episode unfinished once the rows queued before this are written, and
        leave them in its ``.partial`` for salvage (the tick gave up on it: a camera)."""
        self._put("keep", job, reason)

    def submit_discard(self, job: EpisodeJob) -> Future[EpisodeGone]:
        done: Future[EpisodeGone] = Future()
        self._put("discard", job, done)
        return done

    def close(self, timeout_s: float = 30.0) -> None:
        """Finish the queued jobs, then end the thread (waits up to ``timeout_s``)."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._jobs.put(("close", None, None))
            self._thread.join(timeout=timeout_s)

    def _put(self, kind: str, job: EpisodeJob | None, payload: object) -> None:
        if self._closed:
            raise RuntimeError("the recorder is closed")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
            self._thread.start()
        self._jobs.put((kind, job, payload))

    # -- the writer thread --------------------------------------------------------------
    def _run(self) -> None:
        try:
            while True:
                kind, job, payload = self._jobs.get()
                if kind == "close" or job is None:
                    return
                if kind == "row":
                    try:
                        self._write_row(job, cast(Row, payload))
                    finally:
                        with self._room:
                            self._backlog -= 1
                            self._room.notify_all()
                elif kind == "open":
                    self._open(job)
                elif kind == "finish":
                    self._finish(job, *cast(_Finish, payload))
                elif kind == "discard":
                    self._discard(job, cast("Future[EpisodeGone]", payload))
                elif kind == "keep" and job.writer is not None:
                    self._keep(job, cast(str, payload))
        finally:
            if self.frames is not None:
                self.frames.release_render_thread()

    def _open(self, job: EpisodeJob) -> None:
        from gelloforce.episode import EpisodeWriter, next_episode_index

        try:
            index = next_episode_index(job.out_dir) if job.index is None else job.index
            job.writer = EpisodeWriter(
                job.out_dir,
                index,
                cameras=job.cameras,
                dof=8,
                metadata=job.metadata,
                reserve_bytes=RESERVE_BYTES,
            )
        except Exception as exc:
            job.failed = f"could not open the episode in {job.out_dir}: {_why(exc, job)}"
            if _disk_full(exc, job.out_dir):
                job.failed += "; episodes saved before are kept"
            job.opened.set_exception(RuntimeError(job.failed))
            return
        job.opened.set_result(job.writer.final_path)

    def _write_row(self, job: EpisodeJob, row: Row) -> None:
        # A row the tick handed over before it gave up on the episode (``failed`` set by
        # the tick, a "keep" queued behind) is still written: it is kept with the rest.
        if job.writer is None:
            return  # the episode failed, was kept or discarded; its queued rows go with it
        try:
            images: dict[str, np.ndarray] = {}
            if job.cameras:
                frames = self.frames
                assert frames is not None  # the recorder refuses cameras without frames
                for name, (height, width) in job.cameras.items():
                    images[name] = frames.render_snapshot(row.snapshot, name, width, height)
            job.writer.append(images=images, **row.fields)
        except Exception as exc:
            # An episode with a hole in it is not a demonstration: end it, keep the loop,
            # and keep the rows so far (they are whole; a failed write leaves the last
            # checkpoint's): salvage makes an episode marked interrupted of them.
            self._keep(job, f"recording aborted after {job.written} steps: {_why(exc, job)}")
            return
        job.written += 1

    def _keep(self, job: EpisodeJob, reason: str) -> None:
        """End the episode that cannot go on (a full disk, a camera, a failed write), its
        rows left in the ``.partial`` for salvage.

        ``failed`` (which stops the tick) is set once the file is closed, so that the
        reason it gives says where the rows are; the rows queued meanwhile are dropped."""
        writer, job.writer = job.writer, None
        job.failed = reason if writer is None else f"{reason}; {_kept(writer, reason)}"

    def _finish(
        self, job: EpisodeJob, success: bool, extra: dict[str, object], done: Future[EpisodeSaved]
    ) -> None:
        if job.failed is not None or job.writer is None:
            done.set_exception(RuntimeError(job.failed or "the episode was not opened"))
            return
        writer, job.writer = job.writer, None
        try:
            if job.dropped:
                extra = {**extra, "dropped_steps": job.dropped}
            path = writer.finish(success, extra)
        except Exception as exc:
            job.failed = f"could not finish the episode: {_why(exc, job)}"
            if writer.state == "open" and _disk_full(exc, job.out_dir):
                job.failed += f"; {_kept(writer, job.failed)}"
            elif writer.state == "open":  # never a complete file (EpisodeNotPublishedError)
                with contextlib.suppress(OSError):
                    writer.discard()
            done.set_exception(RuntimeError(job.failed))
            return
        done.set_result({"path": str(path), "steps": job.written, "dropped": job.dropped})

    def _discard(self, job: EpisodeJob, done: Future[EpisodeGone]) -> None:
        writer, job.writer = job.writer, None
        if writer is not None:
            try:
                writer.discard()
            except Exception as exc:
                done.set_exception(exc)
                return
        done.set_result({"discarded": True})


def _why(exc: BaseException, job: EpisodeJob) -> str:
    """The failure in words; a full disk named as such, with its folder and free space
    (measured before the episode's own file is deleted, which frees some). What became
    of the episode is the caller's to add, except for a complete episode that could not
    be published, whose error says where it is kept."""
    from gelloforce.episode.disk_space import free_space_text, is_disk_full
    from gelloforce.episode.writer import EpisodeNotPublishedError

    if is_disk_full(exc, job.out_dir):
        full = (
            f"the data disk is full ({job.out_dir}: {free_space_text(job.out_dir)}, "
            f"{RESERVE_BYTES // 2**20} MiB are kept for the database)"
        )
        return f"{full}; {exc}" if isinstance(exc, EpisodeNotPublishedError) else full
    return str(exc) or type(exc).__name__


def _kept(writer: EpisodeWriter, reason: str) -> str:
    """Leave the writer's rows in its ``.partial`` (:meth:`EpisodeWriter.keep`); where they
    are and how to make an episode of them, in words."""
    steps = writer.num_steps
    kept = writer.keep(reason)  # logs its own errors
    partial = writer.partial_path
    if kept == 0:
        return "no step had reached the disk, so nothing was kept; episodes saved before are kept"
    held = f"{steps} steps are kept" if kept == steps else f"{kept} of its {steps} steps are kept"
    return (
        f"{held} in {partial}: `gelloforce dataset salvage {partial}` makes them an episode "
        "marked interrupted once there is space (serve does it when it next starts); "
        "episodes saved before are kept"
    )


def _disk_full(exc: BaseException, folder: Path) -> bool:
    from gelloforce.episode.disk_space import is_disk_full

    return is_disk_full(exc, folder)
