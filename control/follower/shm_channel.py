"""Latest-value channels between the control process and the robot's 1 kHz process.

One writer, any number of readers, no locks and no pickling per tick: a seqlock over a
``multiprocessing.shared_memory`` block. The writer makes the sequence number odd, writes
the payload, makes it even again; a reader copies the payload between two reads of the
sequence number and retries if they differ or are odd (a write was under way). Each
number is one aligned 8-byte store, and each step is a separate call into numpy, which
the interpreter cannot reorder; on x86-64 the CPU keeps stores, and loads, in program
order, which is all a seqlock needs (a weakly ordered CPU would need fences that Python
cannot issue: this module is for x86-64 hosts, which is what drives a Franka).

The block is a file in ``/dev/shm`` mapped by both processes (``multiprocessing``'s
``SharedMemory`` would register it with a resource tracker that, in a spawned child,
unlinks it or warns about a leak when the child exits).

Besides the seqlocked vectors a block carries a few int64 words (status, requests),
each written by one side only, and a text field for the fault reason, which is written
before the status word that announces it.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

_SEQ_BYTES = 8


@dataclass(frozen=True)
class Layout:
    """Sizes of a block: ``state`` floats (robot to control), ``target`` floats (control to
    robot), ``words`` int64 flags, ``text`` bytes of fault reason."""

    state: int
    target: int
    words: int = 8
    text: int = 1024

    @property
    def size(self) -> int:
        return 2 * _SEQ_BYTES + 8 * (self.state + self.target + self.words) + 8 + self.text


class SeqlockArray:
    """A float64 vector behind a sequence number (see the module docstring)."""

    def __init__(self, seq: np.ndarray, data: np.ndarray) -> None:
        self._seq = seq
        self._data = data

    def write(self, values: np.ndarray) -> None:
        self._seq[0] += 1
        self._data[:] = values
        self._seq[0] += 1

    @property
    def sequence(self) -> int:
        return int(self._seq[0])

    def try_read(self) -> tuple[np.ndarray, int] | None:
        """One attempt, never waiting: a consistent copy, or None while a write is under
        way. The 1 kHz robot loop uses this: a writer descheduled mid-write (a loaded
        machine) must cost it one cycle on the previous target, never a fault."""
        before = int(self._seq[0])
        if before & 1:
            return None
        out = self._data.copy()
        return (out, before) if int(self._seq[0]) == before else None

    def read(self, timeout_s: float = 0.01) -> tuple[np.ndarray, int]:
        """A consistent copy and its sequence number (even; 0 = never written)."""
        deadline = time.monotonic() + timeout_s
        while True:
            before = int(self._seq[0])
            if not before & 1:
                out = self._data.copy()
                if int(self._seq[0]) == before:
                    return out, before
            if time.monotonic() > deadline:
                raise TimeoutError("seqlock writer never finished a write (did it die mid-write?)")


class SharedBlock:
    """The shared memory of one robot connection: both channels, the words and the text.

    The control process creates it (``name=None``) and removes it on ``close``; the robot
    process attaches by ``name`` (the file's path).
    """

    def __init__(self, layout: Layout, name: str | None = None) -> None:
        self.layout = layout
        self._owner = name is None
        if name is None:
            shm_dir = "/dev/shm" if os.path.isdir("/dev/shm") else None
            fd, name = tempfile.mkstemp(prefix="gelloforce-fr3-", dir=shm_dir)
            os.ftruncate(fd, layout.size)
        else:
            fd = os.open(name, os.O_RDWR)
        try:
            self._map = mmap.mmap(fd, layout.size)
        finally:
            os.close(fd)
        self.name = name
        buf = memoryview(self._map)
        offset = 0

        def take(count: int, dtype: type) -> np.ndarray:
            nonlocal offset
            arr = np.ndarray((count,), dtype=dtype, buffer=buf, offset=offset)
            offset += count * np.dtype(dtype).itemsize
            return arr

        state_seq, target_seq = take(1, np.int64), take(1, np.int64)
        self.state = SeqlockArray(state_seq, take(layout.state, np.float64))
        self.target = SeqlockArray(target_seq, take(layout.target, np.float64))
        self.words = take(layout.words, np.int64)
        self._text_len = take(1, np.int64)
        self._text = take(layout.text, np.uint8)
        buf.release()

    def write_text(self, text: str) -> None:
        raw = text.encode("utf-8", "replace")[: self.layout.text]
        self._text[: len(raw)] = np.frombuffer(raw, dtype=np.uint8)
        self._text_len[0] = len(raw)

    def read_text(self) -> str:
        n = int(self._text_len[0])
        return bytes(self._text[:n]).decode("utf-8", "replace")

    def close(self) -> None:
        # Views into the buffer must go before the mapping can close.
        del self.state, self.target, self.words, self._text_len, self._text
        # BufferError: a caller still holds a view; the OS frees the mapping at exit.
        with contextlib.suppress(BufferError):
            self._map.close()
        if self._owner:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.name)
