"""MAVLink 2 signing keys from key files, and which unsigned frames a signed link accepts.

A key file holds text (whitespace around it ignored): 64 hexadecimal digits are the 32-byte key
in hex; any other text is a passphrase, hashed with SHA-256 as MAVProxy's ``signing setup`` does.
The SITL's loader (``coaxgcs.sitl.server.load_signing_key``) reads files the same way.

Both sides of a link load the same file the same way, so the ground station
(``--signing-key FILE``) and the SITL agree on the key.
"""

from __future__ import annotations

import hashlib
import string
from pathlib import Path

from coaxgcs.errors import ConfigError
from coaxgcs.link.codec import mavlink

KEY_LENGTH = 32

#: The only frames accepted unsigned on a signed link: radio modems inject RADIO_STATUS
#: themselves and cannot sign it. pymavlink also asks this about frames with a *bad* signature,
#: so nothing that commands or reports the vehicle may be on this list.
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


def key_from_text(text: str, source: str = "<key>") -> bytes:
    """The 32-byte secret a key file's text stands for."""
    text = text.strip()
    if not text:
        raise ConfigError(source, None, "the signing key file is empty")
    if len(text) == 2 * KEY_LENGTH and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(path: Path | str) -> bytes:
    """Read a signing key file (see the module docstring for the formats)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(p, None, "signing key file not found") from None
    except OSError as exc:
        raise ConfigError(p, None, f"cannot read the signing key: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(p, None, "expected 64 hex digits or a passphrase (text)") from None
    return key_from_text(text, str(p))


def allow_unsigned(_mav: object, msg_id: int) -> bool:
    """pymavlink's ``allow_unsigned_callback``: accept only :data:`UNSIGNED_ALLOWED`."""
    return msg_id in UNSIGNED_ALLOWED
