"""MAVLink 2 signing for the link: the key file, the timestamp that never goes backwards, and
the check of every incoming frame.

The wire format (MAVLink 2, "Message signing"): a signed frame has incompat flag 0x01 and a
13-byte block after the CRC: link id (1), timestamp (6, little endian, 10 us units since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(key + every byte before the
signature). A receiver keeps the newest timestamp per stream (link id, sysid, compid): a frame
not newer is a replay; a stream it has not seen is accepted only if its timestamp is at most
one minute behind its own. What the firmware does, read in its source and measured on SITL
(docs/firmware-differences.md):

- ArduPilot (libraries/GCS_MAVLink/GCS_Signing.cpp): SETUP_SIGNING, while disarmed only,
  stores key and timestamp and enables signing on every channel; it then signs everything it
  sends; it accepts unsigned (or wrongly signed) frames only on channel 0 (SERIAL0, USB) and
  RADIO_STATUS / RADIO on any link; it starts at the stored timestamp + 60 s and saves it every
  30 s. The C library checks the signature before the timestamp.
- PX4 (src/modules/mavlink/mavlink_sign_control.cpp, MAV_SIGN_CFG): added after the PX4 SITL
  build in ../shared/sitl; that build neither signs nor checks.

pymavlink 2.4.50 records a stream's timestamp *before* it compares the signature
(MAVLink.check_signature), so one forged frame with a large timestamp would make every later
genuine frame of that stream look like a replay; its stream table is also unbounded. The link
therefore lets pymavlink sign what we send and decides about incoming frames here, signature
first, with at most ``MAX_STREAMS`` streams, as the firmware's C library does.

The key file holds the 32-byte key as 64 hex digits (one line; ``openssl rand -hex 32``), and
must not be readable or writable by group or others.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import math
import os
import stat
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from companion.config.fields import bounded, check_fields, documented

log = logging.getLogger(__name__)

KEY_BYTES = 32
MAVLINK_EPOCH_UNIX_S = 1420070400          # 2015-01-01 00:00:00 UTC
TICKS_PER_S = 100_000                      # the timestamp counts 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S       # a new stream may be this far behind us
RESTART_MARGIN = 60 * TICKS_PER_S          # after a restart: persisted + this (ArduPilot's)
SAVE_INTERVAL_S = 10.0                     # persist at least this often (< margin)
MAX_STREAMS = 16                           # MAVLINK_MAX_SIGNING_STREAMS of the C library
SIGNATURE_BLOCK_LEN = 13
IFLAG_SIGNED = 0x01
REJECT_LOG_INTERVAL_S = 5.0
REASONS = ("unsigned", "bad_signature", "replay", "old_timestamp", "too_many_streams")
STATE_DIRECTORY_ENV = "STATE_DIRECTORY"    # set by systemd's StateDirectory=
TIMESTAMP_FILE_NAME = "signing-timestamp"


class SigningSetupError(ValueError):
    """The key or timestamp file cannot be used; the message says what to fix."""


@dataclass(frozen=True)
class SigningParams:
    """MAVLink 2 signing of the link (``connection.signing``)."""

    key_file: str | None = documented(
        None, "file holding the 32-byte signing key as 64 hex digits (mode 0600 or 0400); "
        "null = no signing",
    )
    require_signed: bool = documented(
        False, "true: drop unsigned frames too (wrongly signed and replayed ones are always "
        "dropped once a key is set)",
    )
    link_id: int = bounded(0, lo=0, hi=255, doc="link id written in our signatures")
    timestamp_file: str | None = documented(
        None, "where the last signing timestamp is kept across restarts; null = "
        "$STATE_DIRECTORY/signing-timestamp under systemd, else KEY_FILE.timestamp",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.require_signed and self.key_file is None:
            raise ValueError("require_signed needs key_file (the key to check signatures with)")
        for name in ("key_file", "timestamp_file"):
            value = getattr(self, name)
            if value is not None and not value.strip():
                raise ValueError(f"{name} must be a path or null, got {value!r}")

    @property
    def enabled(self) -> bool:
        return self.key_file is not None

    def timestamp_path(self) -> Path:
        """The timestamp file: timestamp_file, else under $STATE_DIRECTORY, else by the key."""
        if self.timestamp_file is not None:
            return Path(self.timestamp_file)
        state = os.environ.get(STATE_DIRECTORY_ENV, "").split(":")[0]
        if state:
            return Path(state) / TIMESTAMP_FILE_NAME
        return Path(f"{self.key_file}.timestamp")


# ------------------------------------------------------------------------- files
def _private(path: Path, what: str) -> os.stat_result:
    """stat of a regular file that group and others cannot read or write."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise SigningSetupError(f"{what} {path}: no such file") from None
    except OSError as exc:
        raise SigningSetupError(f"{what} {path}: cannot read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningSetupError(f"{what} {path}: not a regular file")
    if st.st_mode & 0o066:
        raise SigningSetupError(
            f"{what} {path}: mode {stat.S_IMODE(st.st_mode):04o} lets group or others read "
            f"or write it; run: chmod 600 {path}")
    return st


def load_key(path: str | Path) -> bytes:
    """The 32-byte key from a file of 64 hex digits (surrounding whitespace allowed).
    SigningSetupError for a missing, unreadable or too open file, or other content."""
    path = Path(path)
    _private(path, "signing key file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SigningSetupError(f"signing key file {path}: cannot read: {exc.strerror}") from None
    text = data.strip()
    if len(data) == KEY_BYTES and len(text) != 2 * KEY_BYTES:
        raise SigningSetupError(
            f"signing key file {path}: holds 32 raw bytes; this file must hold the key as 64 "
            f"hex digits: xxd -p -c 32 RAWFILE > {path}")
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise SigningSetupError(
            f"signing key file {path}: must hold the 32-byte key as 64 hex digits "
            f"(got {len(data)} bytes); make one with: openssl rand -hex 32 > {path}")
    return key


def unix_to_ticks(unix_s: float) -> int:
    """Signing timestamp (10 us since 2015-01-01) of a Unix time."""
    return max(0, int((unix_s - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S))


class TimestampStore:
    """The last signing timestamp we used, in a one-line text file written atomically."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def load(self) -> int | None:
        """The stored timestamp, None when the file does not exist yet."""
        try:
            text = self.path.read_text(encoding="ascii")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            raise SigningSetupError(f"signing timestamp file {self.path}: cannot read: "
                                    f"{exc}") from None
        try:
            value = int(text.strip())
            if not 0 <= value < 1 << 48:
                raise ValueError
        except ValueError:
            raise SigningSetupError(
                f"signing timestamp file {self.path}: not a timestamp ({text[:40]!r}); it "
                f"must hold one integer (10 us since 2015-01-01). If it was damaged, write a "
                f"value at least as large as the last one used, e.g. today's: "
                f"{unix_to_ticks(time.time())}") from None
        return value

    def save(self, ticks: int) -> None:
        """Write ticks atomically (temporary file, fsync, rename), mode 0600."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, f"{ticks}\n".encode("ascii"))
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.path)

    def check_writable(self) -> None:
        """SigningSetupError unless the file's directory exists and we may write there."""
        parent = self.path.parent
        if not parent.is_dir():
            raise SigningSetupError(f"signing timestamp file {self.path}: directory {parent} "
                                    f"does not exist")
        if not os.access(parent, os.W_OK):
            raise SigningSetupError(
                f"signing timestamp file {self.path}: cannot write in {parent}; set "
                f"connection.signing.timestamp_file to a writable place (the systemd unit's "
                f"StateDirectory, /var/lib/scp-companion)")


def check_signing(params: SigningParams) -> None:
    """What check-config and the start verify: the key loads, the timestamp file reads."""
    if not params.enabled:
        return
    load_key(params.key_file)
    store = TimestampStore(params.timestamp_path())
    store.load()
    store.check_writable()


def start_timestamp(now_unix_s: float, persisted: int | None) -> int:
    """Where our timestamp starts: the clock, but never before persisted + RESTART_MARGIN (a
    clock that is behind, e.g. a board without a real-time clock, must not reuse values)."""
    now = unix_to_ticks(now_unix_s)
    return now if persisted is None else max(now, persisted + RESTART_MARGIN)


# ------------------------------------------------------------------------- frames
def signature(key: bytes, frame_without_signature: bytes) -> bytes:
    """The 6 signature bytes over header, payload, CRC, link id and timestamp."""
    return hashlib.sha256(key + frame_without_signature).digest()[:6]


@dataclass
class _Verdict:
    reason: str | None   # None: accepted
    stream: tuple[int, int, int] | None = None


class FrameVerifier:
    """Checks incoming frames against the key: signature first, then the stream's timestamp
    (``check``); counts rejections as ``rejected_signing_REASON`` (they appear in the
    daemon's summary under ``rejected``), accepted frames as ``signing_good`` or
    ``signing_unsigned_accepted``, and logs rejections at most every 5 s."""

    def __init__(self, key: bytes, require_signed: bool, counters: Counter[str],
                 own_timestamp: Callable[[], int], raise_timestamp: Callable[[int], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._key = key
        self.require_signed = require_signed
        self.counters = counters
        self._own = own_timestamp
        self._raise = raise_timestamp
        self._clock = clock
        self.streams: dict[tuple[int, int, int], int] = {}
        self._next_log_s = -math.inf

    def verdict(self, buf: bytes) -> _Verdict:
        """Why the frame is refused (a REASONS entry), or None: accept."""
        if len(buf) < 12 or buf[0] != 0xFD or not buf[2] & IFLAG_SIGNED:
            return _Verdict(None if not self.require_signed else "unsigned")
        if len(buf) < 10 + 2 + SIGNATURE_BLOCK_LEN:
            return _Verdict("bad_signature")
        if not hmac.compare_digest(signature(self._key, buf[:-6]), buf[-6:]):
            return _Verdict("bad_signature")
        link_id = buf[-13]
        ticks = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, buf[5], buf[6])
        last = self.streams.get(stream)
        if last is None:
            if len(self.streams) >= MAX_STREAMS:
                return _Verdict("too_many_streams", stream)
            if ticks + NEW_STREAM_WINDOW < self._own():
                return _Verdict("old_timestamp", stream)
        elif ticks <= last:
            return _Verdict("replay", stream)
        self.streams[stream] = ticks
        self._raise(ticks)
        return _Verdict(None, stream)

    def check(self, buf: bytes, what: str) -> bool:
        """True to accept the frame; a refusal is counted and logged."""
        v = self.verdict(bytes(buf))
        if v.reason is None:
            if len(buf) > 2 and buf[0] == 0xFD and buf[2] & IFLAG_SIGNED:
                self.counters["signing_good"] += 1
            else:
                self.counters["signing_unsigned_accepted"] += 1
            return True
        self.counters[f"rejected_signing_{v.reason}"] += 1
        now = self._clock()
        if now >= self._next_log_s:
            self._next_log_s = now + REJECT_LOG_INTERVAL_S
            totals = " ".join(f"{r}={self.counters[f'rejected_signing_{r}']}" for r in REASONS)
            log.warning("dropping a %s frame (%s) from sysid=%d compid=%d; rejected so far: %s",
                        v.reason.replace("_", " "), what, buf[5] if len(buf) > 6 else -1,
                        buf[6] if len(buf) > 6 else -1, totals)
        return False


class SigningSession:
    """Signing on a link: loads the key, starts the timestamp where it may, signs what the
    pymavlink connection sends and checks what arrives (``accept``); ``tick`` keeps our
    timestamp at least the clock and persists it, ``close`` persists it once more.

    ``attach(conn)`` on every (re)opened connection: pymavlink signs outgoing frames with
    ``conn.mav.signing`` (its timestamp goes up by one per frame), and its own incoming check
    is replaced (see the module docstring) by ``accept``."""

    def __init__(self, params: SigningParams, counters: Counter[str],
                 wall_clock: Callable[[], float] = time.time,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not params.enabled:
            raise ValueError("SigningSession needs a key_file")
        self.params = params
        self.key = load_key(params.key_file)
        self.store = TimestampStore(params.timestamp_path())
        self._wall = wall_clock
        self._clock = clock
        self.timestamp = start_timestamp(wall_clock(), self.store.load())
        self.store.check_writable()
        self._save(self.timestamp)
        self._state: object | None = None   # conn.mav.signing of the attached connection
        self.verifier = FrameVerifier(self.key, params.require_signed, counters,
                                      self._current, self._raise_to)
        log.warning("signing on: key_file=%s require_signed=%s link_id=%d timestamp=%d "
                    "timestamp_file=%s", params.key_file, params.require_signed,
                    params.link_id, self.timestamp, self.store.path)

    def _save(self, ticks: int) -> None:
        try:
            self.store.save(ticks)
        except OSError as exc:
            raise SigningSetupError(f"signing timestamp file {self.store.path}: cannot write: "
                                    f"{exc.strerror}") from None
        self._saved = ticks
        self._next_save_s = self._clock() + SAVE_INTERVAL_S

    def _current(self) -> int:
        if self._state is not None:
            self.timestamp = max(self.timestamp, self._state.timestamp)
        return self.timestamp

    def _raise_to(self, ticks: int) -> None:
        """A valid frame's timestamp: ours goes at least that far (as the C library does)."""
        self.timestamp = max(self._current(), ticks)
        if self._state is not None:
            self._state.timestamp = self.timestamp

    def attach(self, conn: object) -> None:
        """Sign on this connection from our current timestamp; route its check to us."""
        mav = conn.mav
        s = mav.signing
        s.secret_key = self.key
        s.link_id = self.params.link_id
        s.sign_outgoing = True
        s.timestamp = self._current()
        s.allow_unsigned_callback = lambda _mav, _msg_id: True  # we decide, in accept()
        mav.check_signature = lambda _buf, _sys, _comp: False   # pymavlink's check: unused
        self._state = s

    def accept(self, msg: object) -> bool:
        """True to hand the message on; False: dropped and counted by reason."""
        return self.verifier.check(msg.get_msgbuf(), msg.get_type())

    def tick(self) -> None:
        """Keep our timestamp at least the wall clock; persist every SAVE_INTERVAL_S, or at
        once when it ran ahead of the saved value by half the restart margin."""
        ticks = max(self._current(), unix_to_ticks(self._wall()))
        self._raise_to(ticks)
        if self._clock() >= self._next_save_s or ticks - self._saved > RESTART_MARGIN // 2:
            try:
                self._save(ticks)
            except SigningSetupError as exc:
                log.warning("%s", exc)
                self._next_save_s = self._clock() + SAVE_INTERVAL_S

    def close(self) -> None:
        try:
            self._save(self._current())
        except SigningSetupError as exc:
            log.warning("%s", exc)
