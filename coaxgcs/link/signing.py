"""MAVLink 2 signing: keys from key files, which unsigned frames a signed link accepts, and the
receive-side signature check both ends of a link use.

A key file holds text (whitespace around it ignored): 64 hexadecimal digits are the 32-byte key
in hex; any other text is a passphrase, hashed with SHA-256 as MAVProxy's ``signing setup`` does.
A file that is not text (not UTF-8, or holding control characters) is refused: a raw binary
key is not one of the formats, and hashing it as a passphrase would silently give another key.
Both sides of a link (the ground station's ``--signing-key FILE`` and the SITL's) load the same
file through :func:`load_key`, so they agree on the key.

The receive check (:func:`install_checked_signing`) replaces pymavlink 2.4.50's, which stores a
stream's timestamp *before* it checks the signature: one frame with a wrong key and a timestamp
a year ahead then makes every genuine frame of that (link id, system, component) stream "old",
locking the real peer out (issue 10 item 2). Here, as in the reference C implementation, the
signature is checked first, and only a valid frame may advance a stream's timestamp; a frame
stamped more than :data:`MAX_AHEAD_S` ahead of this side's own clock is refused even when its
signature is valid.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import string
import time
from collections.abc import Callable
from pathlib import Path

from coaxgcs.errors import ConfigError
from coaxgcs.wire.codec import mavlink

KEY_LENGTH = 32
#: MAVLink signing timestamps count 10 µs units since 2015-01-01 00:00 UTC (this, in Unix s).
SIGNING_EPOCH_S = 1420070400
_TICKS_PER_S = 100_000
#: A signed frame may be stamped at most this far ahead of the receiver's clock.
MAX_AHEAD_S = 60.0
#: A new stream may start at most this far behind the receiver's timestamp (the spec's minute).
MAX_BEHIND_NEW_STREAM_S = 60.0

#: The only frames accepted unsigned on a signed link: radio modems inject RADIO_STATUS
#: themselves and cannot sign it. pymavlink also asks this about frames with a *bad* signature,
#: so nothing that commands or reports the vehicle may be on this list.
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


def key_from_text(text: str, source: str = "<key>") -> bytes:
    """The 32-byte secret a key file's text stands for."""
    text = text.strip()
    if not text:
        raise ConfigError(source, None, "the signing key file is empty")
    if not text.isprintable():
        raise ConfigError(
            source, None, "expected 64 hex digits or a passphrase (text), found control bytes"
        )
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
        raise ConfigError(
            p, None, "expected 64 hex digits or a passphrase (text), found binary data"
        ) from None
    except ValueError:  # e.g. a NUL in the path itself
        raise ConfigError(p, None, "cannot read the signing key: not a valid path") from None
    return key_from_text(text, str(p))


def allow_unsigned(_mav: object, msg_id: int) -> bool:
    """pymavlink's ``allow_unsigned_callback``: accept only :data:`UNSIGNED_ALLOWED`."""
    return msg_id in UNSIGNED_ALLOWED


def signing_time(unix_s: float) -> int:
    """A Unix time as a MAVLink signing timestamp (10 µs units since 2015)."""
    return int((max(unix_s, SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * _TICKS_PER_S)


def check_signature(
    mav: mavlink.MAVLink,
    msgbuf: bytearray,
    src_system: int,
    src_component: int,
    *,
    clock: Callable[[], float] = time.time,
) -> bool:
    """Whether a signed frame is genuine and new; only then is its stream's timestamp stored.

    Signature first (constant-time compare), then the timestamp: not more than
    :data:`MAX_AHEAD_S` ahead of ``clock``; newer than the last one accepted on its
    (link id, system, component) stream; a stream not seen before may start at most
    :data:`MAX_BEHIND_NEW_STREAM_S` behind this side's timestamp.
    """
    sig = mav.signing
    key = sig.secret_key
    if key is None or len(msgbuf) < 13:
        return False
    digest = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return False
    timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
    if timestamp > signing_time(clock()) + int(MAX_AHEAD_S * _TICKS_PER_S):
        return False
    stream = (msgbuf[-13], src_system, src_component)
    last = sig.stream_timestamps.get(stream)
    if last is not None:
        if timestamp <= last:
            return False  # replayed or older
    elif timestamp + int(MAX_BEHIND_NEW_STREAM_S * _TICKS_PER_S) < sig.timestamp:
        return False
    sig.stream_timestamps[stream] = timestamp
    # what we send next is stamped after the newest genuine timestamp, as the spec asks
    sig.timestamp = max(sig.timestamp, timestamp)
    return True


def install_checked_signing(mav: mavlink.MAVLink, clock: Callable[[], float] = time.time) -> None:
    """Make ``mav`` (a pymavlink ``MAVLink`` parser with a key set) verify incoming signatures
    with :func:`check_signature` instead of its own check (module docstring).

    pymavlink's parser calls ``self.check_signature(msgbuf, src_system, src_component)`` for
    every signed frame once a key is set; the instance attribute takes precedence.
    """
    setattr(mav, "check_signature", functools.partial(check_signature, mav, clock=clock))  # noqa: B010
