"""Where the page's files are."""

from pathlib import Path

#: The page, its scripts and styles (``haptwin/web``).
WEB_DIR = Path(__file__).resolve().parent.parent / "web"
