"""Whether a folder's file system takes writes again (a full disk that had room made).

A failed write is remembered (``Database.error``, ``TrialRecorder.storage_error``) so
that ``/api/health`` shows it; when nothing else is waiting to be written, a probe
decides whether it still stands: a scratch file is written, synced and removed.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

#: Bytes a probe writes: several SQLite pages and a WAL frame's worth, more than the
#: next write of a trial's end or a recorder chunk needs.
PROBE_BYTES = 256 * 1024


def has_room(folder: Path, nbytes: int = PROBE_BYTES) -> bool:
    """Whether ``nbytes`` can be written and synced in ``folder`` now (the scratch file
    is removed either way)."""
    probe = Path(folder) / f".haptwin-probe-{uuid.uuid4().hex[:8]}"
    try:
        with open(probe, "wb") as f:
            f.write(b"\0" * nbytes)
            f.flush()
            os.fsync(f.fileno())
    except OSError:
        return False
    finally:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
    return True
