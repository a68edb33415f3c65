"""Rerun's web viewer for replays in the page, from the installed ``rerun-sdk``.

``rerun.serve_web_viewer`` serves the viewer's files (its page, ``re_viewer.js`` and
``re_viewer_bg.wasm``) over HTTP from the console's process, on a loopback port only.
The console relays them under ``/replay/viewer/`` behind its token
(``server.routes.replay``), so the browser needs no second port and nothing from the
internet: the viewer's page is served without its web-font links, with analytics off,
and with a Content-Security-Policy that lets it load from the console's origin alone.
The viewer is started on the first replay and runs as long as the console does. Its
loopback port serves the viewer's program only, the same for everyone: a recording
reaches the viewer from the console's own routes, which need the token.
"""

from __future__ import annotations

import inspect
import re
import socket
import threading
import urllib.request
from collections.abc import Iterator

from haptwin.errors import HaptwinError

#: The files the viewer's page loads; anything else is not relayed.
VIEWER_FILES = frozenset(
    {"index.html", "re_viewer.js", "re_viewer_bg.wasm", "favicon.ico", "apple-touch-icon.png"}
)
#: What the viewer's page may load: the console's origin, inline scripts and styles of
#: its own page, WebAssembly, and data/blob URLs it makes itself. No other host.
CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval'; "
    "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "media-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; "
    "worker-src 'self' blob:; frame-ancestors 'self'"
)
_ATTEMPTS = 3
_EXTERNAL_LINK = re.compile(r"<link\b[^>]*\bhref=\"https?://[^>]*>", re.S)
_ANALYTICS = re.compile(r"<meta\s+name=\"rerun-analytics\"[^>]*>", re.S)
_CHUNK = 1 << 20


class ReplayViewerError(HaptwinError):
    """The web viewer cannot be started or reached; the message says why."""


def offline_page(html: str) -> str:
    """The viewer's page without what it would fetch from the internet (the web-font
    stylesheet and its preconnects) and with its analytics off."""
    html = _EXTERNAL_LINK.sub("", html)
    off = '<meta name="rerun-analytics" content="off" />'
    if _ANALYTICS.search(html):
        return _ANALYTICS.sub(off, html)
    return html.replace("<head>", f"<head>\n    {off}", 1)


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ReplayViewer:
    """One web viewer per console process, started on first use (``start``).

    Args:
        host: the loopback address its HTTP port binds to.
    """

    def __init__(self, host: str = "127.0.0.1") -> None:
        self.host = host
        self.port: int | None = None
        self._page: str | None = None
        self._lock = threading.Lock()

    def start(self) -> int:
        """Start the viewer if it is not running; its port."""
        with self._lock:
            if self.port is not None:
                return self.port
            try:
                import rerun as rr
            except ImportError as exc:  # pragma: no cover - a dependency of haptwin
                raise ReplayViewerError(f"rerun-sdk is not installed: {exc}") from None
            serve = getattr(rr, "serve_web_viewer", None)
            if serve is None or "bind_ip" not in inspect.signature(serve).parameters:
                raise ReplayViewerError(
                    f"rerun-sdk {rr.__version__} cannot serve its web viewer on loopback "
                    "only (rerun.serve_web_viewer(bind_ip=...)); upgrade rerun-sdk"
                )
            last = ""
            for _ in range(_ATTEMPTS):  # a free port can be taken before the viewer binds
                port = _free_port(self.host)
                try:
                    serve(bind_ip=self.host, web_port=port, open_browser=False)
                except RuntimeError as exc:
                    last = str(exc)
                    continue
                self.port = port
                return port
            raise ReplayViewerError(f"the web viewer did not start: {last}")

    def page(self) -> str:
        """The viewer's page (``offline_page``), fetched once."""
        if self._page is None:
            with self.open("index.html") as upstream:
                self._page = offline_page(upstream.read().decode("utf-8"))
        return self._page

    def open(self, name: str):  # noqa: ANN201 - an http.client.HTTPResponse
        """The viewer's file ``name`` (one of ``VIEWER_FILES``) from its loopback port."""
        if name not in VIEWER_FILES:
            raise KeyError(name)
        port = self.start()
        path = "" if name == "index.html" else name
        try:
            return urllib.request.urlopen(f"http://{self.host}:{port}/{path}", timeout=30)
        except OSError as exc:
            raise ReplayViewerError(f"the web viewer does not answer: {exc}") from None


def chunks(upstream) -> Iterator[bytes]:  # noqa: ANN001 - an http.client.HTTPResponse
    """``upstream``'s body in blocks of 1 MiB, closing it at the end."""
    with upstream:
        while block := upstream.read(_CHUNK):
            yield block


#: The console process's viewer.
VIEWER = ReplayViewer()
