"""The lab's link key, from which each network link session's key is derived
(``control.ipc.link_session``).

Both hosts of a lab hold the same key: in the file ``[link] key_file`` names, else in
``$HAPTWIN_LINK_KEY``, as hexadecimal digits (``python -c "import secrets;
print(secrets.token_hex(32))"`` makes one). Both arm processes on one host may instead
share a fresh random key per start.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from haptwin.control.ipc.link_session import KEY_MIN_BYTES
from haptwin.control.lab_config import NetLinkConfig
from haptwin.errors import ConfigError

ENV = "HAPTWIN_LINK_KEY"


def parse_key(text: str, where: str) -> bytes:
    """The key ``text`` spells in hexadecimal digits; ``ConfigError`` naming ``where``."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        raise ConfigError(where, "must hold the link key as hexadecimal digits") from None
    if len(key) < KEY_MIN_BYTES:
        raise ConfigError(
            where,
            f"the link key must have at least {2 * KEY_MIN_BYTES} hex digits, got {len(digits)}",
        )
    return key


def link_key(config: NetLinkConfig, environ: dict[str, str] | None = None) -> bytes:
    """The link key: from ``config.key_file``, else ``$HAPTWIN_LINK_KEY``, else a fresh one."""
    environ = os.environ if environ is None else environ
    if config.key_file is not None:
        path = Path(config.key_file).expanduser()
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError("link.key_file", f"cannot read {path}: {exc.strerror}") from None
        return parse_key(text, "link.key_file")
    if environ.get(ENV):
        return parse_key(environ[ENV], ENV)
    return secrets.token_bytes(32)
