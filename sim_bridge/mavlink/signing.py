"""MAVLink 2 signing as a signed autopilot does it, for ``scp-sim --signing-key`` and
``scp-sim proxy --signing-key``.

Once keyed, ArduPilot (libraries/GCS_MAVLink/GCS_Signing.cpp, accept_unsigned_callback)
signs everything it sends on every link, each link with its own link id (its channel
number), and drops every frame that is unsigned, wrongly signed or replayed, except
RADIO_STATUS and RADIO (a radio modem's own, unsigned) and anything on channel 0 (SERIAL0, USB
on a flight controller). PX4 with MAV_SIGN_CFG = 2 (mavlink_sign_control.cpp, newer than the
PX4 SITL build here) lets RADIO_STATUS, ADSB_VEHICLE and COLLISION through unsigned. The
stand-in's links stand for telemetry ports, not USB: none of them is channel 0.

The check follows the MAVLink C library (mavlink_signature_check): signature first, then the
stream's (link id, sysid, compid) timestamp must be newer than the last one, and a new stream
at most one minute behind our own timestamp; at most 16 streams. The key file format is the
companion's: 64 hex digits, not readable or writable by group or others.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import math
import stat
import time
from collections import Counter
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

log = logging.getLogger(__name__)

KEY_BYTES = 32
MAVLINK_EPOCH_UNIX_S = 1420070400
TICKS_PER_S = 100_000
NEW_STREAM_WINDOW = 60 * TICKS_PER_S
MAX_STREAMS = 16
LOG_INTERVAL_S = 5.0
UNSIGNED_OK = {
    "ardupilot": frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO}),
    "px4": frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
                      mavlink.MAVLINK_MSG_ID_COLLISION}),
}


class SigningKeyError(ValueError):
    """The key file cannot be used; the message says what to fix."""


def load_key(path: str | Path) -> bytes:
    """The 32-byte key of a file of 64 hex digits that only its owner may read."""
    path = Path(path)
    try:
        st = path.stat()
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key {path}: {exc.strerror}") from None
    if st.st_mode & 0o066:
        raise SigningKeyError(f"signing key {path}: mode {stat.S_IMODE(st.st_mode):04o} lets "
                              f"group or others read or write it; run: chmod 600 {path}")
    try:
        key = bytes.fromhex(data.strip().decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key {path}: must hold 32 bytes as 64 hex digits "
                              f"(openssl rand -hex 32 > {path}), got {len(data)} bytes")
    return key


def now_ticks() -> int:
    """The signing timestamp of now (10 us since 2015-01-01), as a GPS-synced autopilot has."""
    return int((time.time() - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S)


class AutopilotSigning:
    """One key for every link of an autopilot: signs what each link sends (``attach``) and
    decides about each received frame (``accept``), counting refusals by reason."""

    def __init__(self, key: bytes, personality: str = "ardupilot") -> None:
        self.key = key
        self.unsigned_ok = UNSIGNED_OK.get(personality, UNSIGNED_OK["ardupilot"])
        self.streams: dict[tuple[int, int, int], int] = {}
        self.timestamp = now_ticks()
        self.rejected: Counter[str] = Counter()
        self.accepted_unsigned = 0
        self._next_log_s = -math.inf
        self._states: list[Any] = []

    def attach(self, mav: Any, link_id: int) -> None:
        """Sign everything this pymavlink MAVLink object packs, with link_id; its own incoming
        check is replaced by ``accept`` (pymavlink records a stream's timestamp before it
        compares the signature)."""
        s = mav.signing
        s.secret_key, s.link_id, s.sign_outgoing = self.key, link_id, True
        s.timestamp = self._own()
        s.allow_unsigned_callback = lambda _mav, _msg_id: True
        mav.check_signature = lambda _buf, _sys, _comp: False
        self._states.append(s)

    def _own(self) -> int:
        self.timestamp = max([self.timestamp, now_ticks(), *(s.timestamp for s in self._states)])
        return self.timestamp

    def signed_by_key(self, buf: bytes) -> bool:
        """A signed MAVLink 2 frame whose signature this key made (nothing else checked)."""
        return (len(buf) >= 25 and buf[0] == 0xFD and bool(buf[2] & 0x01)
                and hmac.compare_digest(hashlib.sha256(self.key + buf[:-6]).digest()[:6],
                                        buf[-6:]))

    def reason(self, buf: bytes, msg_id: int) -> str | None:
        """Why a frame is refused, or None to accept it."""
        if len(buf) < 12 or buf[0] != 0xFD or not buf[2] & 0x01:
            return None if msg_id in self.unsigned_ok else "unsigned"
        if not self.signed_by_key(buf):
            return None if msg_id in self.unsigned_ok else "bad_signature"
        ticks = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[-13], buf[5], buf[6])
        last = self.streams.get(stream)
        if last is None:
            if len(self.streams) >= MAX_STREAMS:
                return "too_many_streams"
            if ticks + NEW_STREAM_WINDOW < self._own():
                return "old_timestamp"
        elif ticks <= last:
            return "replay"
        self.streams[stream] = ticks
        if ticks > self.timestamp:
            self.timestamp = ticks
            for s in self._states:
                s.timestamp = max(s.timestamp, ticks)
        return None

    def accept(self, msg: Any, link_name: str) -> bool:
        """True to handle the message; a refusal is counted and logged every 5 s."""
        buf = bytes(msg.get_msgbuf())
        why = self.reason(buf, msg.get_msgId())
        if why is None:
            if not (len(buf) > 2 and buf[0] == 0xFD and buf[2] & 0x01):
                self.accepted_unsigned += 1
            return True
        self.rejected[why] += 1
        now = time.monotonic()
        if now >= self._next_log_s:
            self._next_log_s = now + LOG_INTERVAL_S
            log.warning("signing: dropped a %s %s on link=%s from %d/%d; rejected=%s", why,
                        msg.get_type(), link_name, msg.get_srcSystem(), msg.get_srcComponent(),
                        dict(self.rejected))
        return False
