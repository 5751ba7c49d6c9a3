"""MAVLink 2 message signing on the ground-station link, as PX4 does it.

https://mavlink.io/en/guide/message_signing.html. With a key, every outgoing message carries a
signature (link id, a 48-bit timestamp in 10 us since 2015-01-01, and the first 6 bytes of
SHA-256 over key, message and timestamp) and every incoming message must carry a valid one:
an unsigned message, a wrong signature or a timestamp that does not advance on its stream
(link id, system, component) is dropped and counted, before it can make its sender a peer.

PX4's rules (``src/modules/mavlink/mavlink_sign_control.cpp``, docs "MAVLink Message
Signing"), kept here:

* the key lives in a file; no key (no file, or an empty one) means signing is off and
  everything is accepted;
* SETUP_SIGNING with a key provisions signing when there is none, and replaces the key when
  there is one (then it must itself be signed with the current key: unsigned messages never get
  this far); an all-zero key with a zero timestamp disables signing, and only when signed; the
  file is rewritten either way;
* RADIO_STATUS, ADSB_VEHICLE and COLLISION are accepted unsigned (radios and traffic receivers
  cannot sign). This vehicle uses none of them, so nothing unsigned reaches a handler.

Where this differs: the key file is text (64 hex digits, or a passphrase turned into a key by
SHA-256 as MAVProxy's ``signing setup`` does), and without ``--signing-key`` there is no key
store, so SETUP_SIGNING is refused rather than provisioning a key nobody configured.

pymavlink's own check is not used for incoming messages: it records a stream's timestamp before
the signature is verified, so one forged message with a far-future timestamp would make every
later message of a real station "old". Here a timestamp counts only once its signature holds.
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

EPOCH_2015 = 1420070400  # signing timestamps count from 2015-01-01 00:00 UTC
TICKS_PER_SECOND = 100_000  # 10 us units
NEW_STREAM_WINDOW = 60 * TICKS_PER_SECOND  # a new stream may start up to a minute back (spec)
KEY_LENGTH = 32
ALWAYS_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
                             mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
                             mavlink.MAVLINK_MSG_ID_COLLISION})
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


class SigningKeyError(ValueError):
    """The key file cannot be read or written."""


def key_from_text(text: str) -> bytes | None:
    """The key a key file's text stands for: 64 hex digits, else a passphrase hashed with
    SHA-256 (MAVProxy's ``signing setup PASSPHRASE``); None for an empty file (no key)."""
    line = text.strip()
    if not line:
        return None
    if _HEX_KEY.fullmatch(line):
        return bytes.fromhex(line)
    return hashlib.sha256(line.encode("utf-8")).digest()


def load_key(path: Path) -> bytes | None:
    """The key in ``path`` (None: no file or an empty one, i.e. signing is off)."""
    try:
        return key_from_text(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningKeyError(f"{path}: cannot read the signing key ({exc})") from exc


def signing_timestamp(now: float) -> int:
    """A wall-clock time as a signing timestamp (10 us units since 2015)."""
    return max(0, int((now - EPOCH_2015) * TICKS_PER_SECOND))


@dataclass
class SigningStats:
    """Messages dropped at the door, by reason."""

    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0  # a timestamp that did not advance on its stream

    @property
    def dropped(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


class Signing:
    """The link's signing state: checks incoming messages, and ``state`` signs outgoing ones.

    ``state`` is a pymavlink ``MAVLinkSigning``; the link gives it to every MAVLink object it
    packs with, so all channels share one key and one ever-increasing timestamp.
    """

    def __init__(self, path: Path, clock: Callable[[], float] = time.time) -> None:
        self.path = path
        self.stats = SigningStats()
        self.state = mavlink.MAVLinkSigning()
        self.state.timestamp = signing_timestamp(clock())
        self._streams: dict[tuple[int, int, int], int] = {}
        self._use(load_key(path))

    @property
    def enabled(self) -> bool:
        return self.state.secret_key is not None

    def accept(self, msg: mavlink.MAVLink_message) -> bool:
        """True if ``msg`` may be handled: signing is off, or its signature is good and new."""
        if not self.enabled:
            return True
        buf = bytes(msg.get_msgbuf())
        signed = len(buf) > 13 and buf[0] == mavlink.PROTOCOL_MARKER_V2 and (
            buf[2] & mavlink.MAVLINK_IFLAG_SIGNED)
        if not signed:
            self.stats.unsigned += 1
            return msg.get_msgId() in ALWAYS_UNSIGNED
        key = self.state.secret_key
        assert key is not None
        if hashlib.sha256(key + buf[:-6]).digest()[:6] != buf[-6:]:
            self.stats.bad_signature += 1
            return False
        link_id, timestamp = buf[-13], int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(stream)
        stale = timestamp <= last if last is not None else (
            timestamp + NEW_STREAM_WINDOW < self.state.timestamp)
        if stale:
            self.stats.replayed += 1
            return False
        self._streams[stream] = timestamp
        self.state.timestamp = max(self.state.timestamp, timestamp)
        return True

    def setup(self, msg: mavlink.MAVLink_setup_signing_message) -> str:
        """SETUP_SIGNING (already through :meth:`accept`): provision, replace or clear the key
        and rewrite the key file. Returns what happened, for a STATUSTEXT."""
        key = bytes(msg.secret_key)
        blank = not any(key) and msg.initial_timestamp == 0
        if blank and not self.enabled:
            return "Signing already off"
        if len(key) != KEY_LENGTH:
            return "SETUP_SIGNING refused: the key must be 32 bytes"
        new = None if blank else key
        try:
            self._write(new)
        except SigningKeyError as exc:
            return f"SETUP_SIGNING refused: {exc}"
        self._use(new)
        self.state.timestamp = max(self.state.timestamp, msg.initial_timestamp)
        return "Signing disabled" if blank else "Signing key updated"

    def _use(self, key: bytes | None) -> None:
        self.state.secret_key = key
        self.state.sign_outgoing = key is not None
        self._streams.clear()

    def _write(self, key: bytes | None) -> None:
        """Store ``key`` (hex, owner-only permissions; empty for none), as PX4 stores its own."""
        text = "" if key is None else key.hex() + "\n"
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w", encoding="utf-8") as out:
                out.write(text)
        except OSError as exc:
            raise SigningKeyError(f"{self.path}: cannot write the signing key ({exc})") from exc
