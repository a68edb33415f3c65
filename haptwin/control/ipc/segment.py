"""What the shared-memory segments between the console and the loops share: an int64
header, a float64 header whose first slot is the console's heartbeat, and their release
(``ring.TelemetryRing`` for the simulation's control process, ``lab_link.LabLink`` for
the arm processes).
"""

from __future__ import annotations

import time
from multiprocessing import shared_memory
from typing import ClassVar

import numpy as np

#: The float header's slot of the console's heartbeat (``time.monotonic`` of its last beat).
HEARTBEAT_SLOT = 0


class HeaderWord:
    """One int64 word of a segment's header as an attribute: read as ``kind`` (``int``,
    ``bool``, an ``IntEnum``), and written as an int where ``writable``."""

    def __init__(self, index: int, kind: type = int, doc: str = "", writable: bool = False):
        self.index, self.kind, self.writable = index, kind, writable
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, segment, owner: type | None = None):
        if segment is None:
            return self
        return self.kind(int(segment._int[self.index]))

    def __set__(self, segment, value: int) -> None:
        if not self.writable:
            raise AttributeError(f"{self.name} is the loop's to count, not to set")
        segment._int[self.index] = value


class HeaderedSegment:
    """A mapped segment with ``ints`` int64 words, then ``floats`` float64 words.

    A subclass names what it is (``KIND``, for messages) and the error a missing segment
    raises (``MISSING``), and takes ``(shm, owner)`` in its constructor."""

    KIND: ClassVar[str] = "segment"
    MISSING: ClassVar[type[Exception]] = FileNotFoundError

    def __init__(
        self, shm: shared_memory.SharedMemory, owner: bool, ints: int, floats: int
    ) -> None:
        self.shm = shm
        self.owner = owner
        self._ints = ints
        self._int: np.ndarray | None = np.ndarray((ints,), dtype=np.int64, buffer=shm.buf)
        self._float: np.ndarray | None = np.ndarray(
            (floats,), dtype=np.float64, buffer=shm.buf, offset=8 * ints
        )

    @classmethod
    def attach(cls, name: str):
        """Map an existing segment without owning it (it is not unlinked on exit).
        Processes spawned from the console share its resource tracker, where the
        segment is registered once; only the creator unlinks it."""
        try:
            shm = shared_memory.SharedMemory(name=name)
        except FileNotFoundError as exc:
            raise cls.MISSING(f"no {cls.KIND} named {name}") from exc
        return cls(shm, owner=False)

    @property
    def name(self) -> str:
        return self.shm.name

    def beat(self) -> None:
        """The console is alive (called by the console)."""
        self._float[HEARTBEAT_SLOT] = time.monotonic()

    @property
    def heartbeat_word(self) -> tuple[str, int]:
        """(segment name, byte offset) of the heartbeat float64, for the console's
        heartbeat process (``runtime.heartbeat``)."""
        return self.shm.name, 8 * (self._ints + HEARTBEAT_SLOT)

    def heartbeat_age(self) -> float:
        """Seconds since the console's last heartbeat (inf before the first)."""
        beat = float(self._float[HEARTBEAT_SLOT])
        return time.monotonic() - beat if beat > 0 else float("inf")

    def _release(self) -> None:
        """Unmap (the views must be dropped first); the owner also removes the segment."""
        self._int = self._float = None
        self.shm.close()
        if self.owner:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass
