"""Which console pages are on screen: each page's telemetry stream says so.

A page tells its stream ``{"visible": false}`` when its tab is hidden and
``{"visible": true}`` when it is shown again. The 3D view is posed only while some
page looks (``someone_looks``), and the stream sends a hidden page one message a
second instead of 30. With no page connected the view is posed as before (a view
opened on its own).
"""

from __future__ import annotations

import itertools
import threading


class PageVisibility:
    """The console's open pages and whether each is on screen; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pages: dict[int, bool] = {}
        self._ids = itertools.count(1)

    def join(self, visible: bool = True) -> int:
        """A page's stream opened; its id for ``set`` and ``leave``."""
        with self._lock:
            page = next(self._ids)
            self._pages[page] = visible
            return page

    def set(self, page: int, visible: bool) -> None:
        with self._lock:
            if page in self._pages:
                self._pages[page] = visible

    def leave(self, page: int) -> None:
        with self._lock:
            self._pages.pop(page, None)

    def visible(self, page: int) -> bool:
        with self._lock:
            return self._pages.get(page, True)

    def someone_looks(self) -> bool:
        """Whether any page is on screen, or no page is connected at all."""
        with self._lock:
            return not self._pages or any(self._pages.values())

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {"pages": len(self._pages), "visible": sum(self._pages.values())}
