"""MAVLink 2 signing of the link (companion.link.signing): the key file and its permissions,
the timestamp that never goes backwards across restarts, and the check of incoming frames
(signature first, replays, new streams, a bounded stream table), fast and without sockets."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.config.mission import mission_from_dict
from companion.errors import ConfigError, LinkError
from companion.link import LinkParams, MavlinkLink
from companion.link.signing import (
    MAX_STREAMS,
    REASONS,
    RESTART_MARGIN,
    SigningParams,
    SigningSession,
    SigningSetupError,
    TimestampStore,
    load_key,
    start_timestamp,
    unix_to_ticks,
)

KEY = bytes(range(32))
WRONG = bytes(32 - i for i in range(32))
NOW_UNIX_S = 1_781_000_000.0  # 2026-06


def key_file(tmp_path: Path, text: str | bytes = KEY.hex(), mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    path.chmod(mode)
    return path


def frame(key: bytes | None, ticks: int = 0, sysid: int = 1, compid: int = 1,
          link_id: int = 0) -> bytes:
    """A HEARTBEAT as an autopilot sends it: signed with key at ticks, or unsigned."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, ticks
    return mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)


# ----------------------------------------------------------------- key file
def test_key_of_64_hex_digits_with_a_newline_loads(tmp_path):
    assert load_key(key_file(tmp_path, KEY.hex() + "\n")) == KEY
    assert load_key(key_file(tmp_path, KEY.hex().upper(), mode=0o400)) == KEY


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o620, 0o666])
def test_a_key_others_or_the_group_can_read_or_write_is_refused(tmp_path, mode):
    with pytest.raises(SigningSetupError, match=r"group or others.*chmod 600"):
        load_key(key_file(tmp_path, mode=mode))


@pytest.mark.parametrize("content, match", [
    (KEY, "32 raw bytes.*xxd"),
    (KEY.hex()[:-2], "64 hex digits.*got 62 bytes"),
    (KEY.hex() + "00", "64 hex digits"),
    ("zz" * 32, "64 hex digits"),
    (b"\xff" * 64, "64 hex digits"),
    ("", "64 hex digits.*openssl rand -hex 32"),
])
def test_a_key_file_of_the_wrong_size_or_content_says_what_it_must_hold(tmp_path, content,
                                                                         match):
    with pytest.raises(SigningSetupError, match=match):
        load_key(key_file(tmp_path, content))


def test_a_missing_key_file_and_a_directory_are_clear_errors(tmp_path):
    with pytest.raises(SigningSetupError, match="no such file"):
        load_key(tmp_path / "nope.key")
    with pytest.raises(SigningSetupError, match="not a regular file"):
        load_key(tmp_path)


def test_check_config_refuses_a_world_readable_key_naming_the_key(tmp_path):
    path = key_file(tmp_path, mode=0o644)
    doc = {"connection": {"signing": {"key_file": str(path), "require_signed": True}}}
    with pytest.raises(ConfigError, match=r"m.yaml: connection.signing: .*mode 0644.*chmod"):
        mission_from_dict(doc, "m.yaml")
    path.chmod(0o600)
    mission = mission_from_dict(doc, "m.yaml")
    assert mission.connection.signing.require_signed


def test_require_signed_without_a_key_and_unknown_keys_are_config_errors():
    with pytest.raises(ConfigError, match="require_signed needs key_file"):
        mission_from_dict({"connection": {"signing": {"require_signed": True}}}, "m.yaml")
    with pytest.raises(ConfigError, match=r"connection\.signing\.keyfile: unknown key"):
        mission_from_dict({"connection": {"signing": {"keyfile": "x"}}}, "m.yaml")
    with pytest.raises(ConfigError, match="link_id"):
        mission_from_dict({"connection": {"signing": {"link_id": 256}}}, "m.yaml")


def test_the_link_refuses_to_start_with_a_bad_key(tmp_path):
    path = key_file(tmp_path, mode=0o644)
    link = MavlinkLink(LinkParams(url="udpin:127.0.0.1:9",
                                  signing=SigningParams(key_file=str(path))))
    with pytest.raises(LinkError, match=r"connection\.signing: .*chmod 600"):
        link.open()


# ----------------------------------------------------------------- timestamp
def test_ticks_count_10_us_since_2015():
    assert unix_to_ticks(1420070400.0) == 0
    assert unix_to_ticks(1420070401.5) == 150_000
    assert unix_to_ticks(0.0) == 0


def test_start_is_the_clock_but_never_before_the_persisted_value_plus_the_margin():
    now = unix_to_ticks(NOW_UNIX_S)
    assert start_timestamp(NOW_UNIX_S, None) == now
    assert start_timestamp(NOW_UNIX_S, now - 10 * RESTART_MARGIN) == now
    # a clock that went back (no RTC): the persisted value wins
    assert start_timestamp(NOW_UNIX_S, now + 5) == now + 5 + RESTART_MARGIN


def test_timestamp_file_round_trip_atomic_and_private(tmp_path):
    store = TimestampStore(tmp_path / "ts")
    assert store.load() is None
    store.save(123456789)
    assert store.load() == 123456789
    assert (tmp_path / "ts").stat().st_mode & 0o777 == 0o600
    assert not (tmp_path / "ts.tmp").exists()


@pytest.mark.parametrize("text", ["", "abc", "-5", str(1 << 48)])
def test_a_damaged_timestamp_file_is_a_clear_error(tmp_path, text):
    (tmp_path / "ts").write_text(text)
    with pytest.raises(SigningSetupError, match=r"not a timestamp.*at least as large"):
        TimestampStore(tmp_path / "ts").load()


def test_timestamp_file_defaults_to_the_state_directory_then_next_to_the_key(monkeypatch):
    p = SigningParams(key_file="/etc/scp/k")
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    assert p.timestamp_path() == Path("/etc/scp/k.timestamp")
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/scp-companion")
    assert p.timestamp_path() == Path("/var/lib/scp-companion/signing-timestamp")
    assert SigningParams(key_file="k", timestamp_file="/x/t").timestamp_path() == Path("/x/t")


def _session(tmp_path: Path, wall: list[float], mono: list[float],
             require_signed: bool = True) -> SigningSession:
    params = SigningParams(key_file=str(key_file(tmp_path)), require_signed=require_signed,
                           timestamp_file=str(tmp_path / "ts"))
    return SigningSession(params, Counter(), wall_clock=lambda: wall[0], clock=lambda: mono[0])


def test_the_timestamp_never_goes_backwards_across_restarts_even_with_the_clock_back(tmp_path):
    wall, mono = [NOW_UNIX_S], [0.0]
    first = _session(tmp_path, wall, mono)
    start1 = first.timestamp
    assert TimestampStore(tmp_path / "ts").load() == start1   # persisted before any frame
    mono[0] += 5.0
    wall[0] += 5.0
    first.tick()                                 # not yet due: still the start value on disk
    assert TimestampStore(tmp_path / "ts").load() == start1
    mono[0] += 6.0
    wall[0] += 6.0
    first.tick()                                 # due (10 s): the clock's value now
    used = first.timestamp
    assert used == unix_to_ticks(wall[0])
    assert TimestampStore(tmp_path / "ts").load() == used
    first.timestamp += 400_000                   # 4 s of frames sent after the last save...
    # ... and then SIGKILL: no close(). The clock is set back an hour (no RTC).
    wall[0] -= 3600.0
    second = _session(tmp_path, wall, mono)
    assert second.timestamp == used + RESTART_MARGIN > first.timestamp


def test_close_persists_and_a_jump_ahead_is_saved_at_once(tmp_path):
    wall, mono = [NOW_UNIX_S], [0.0]
    s = _session(tmp_path, wall, mono)
    s.timestamp += RESTART_MARGIN               # e.g. a valid peer far ahead raised ours
    s.tick()
    assert TimestampStore(tmp_path / "ts").load() == s.timestamp
    s.timestamp += 7
    s.close()
    assert TimestampStore(tmp_path / "ts").load() == s.timestamp


def test_an_unwritable_state_dir_is_a_clear_error(tmp_path):
    params = SigningParams(key_file=str(key_file(tmp_path)),
                           timestamp_file=str(tmp_path / "missing" / "ts"))
    with pytest.raises(SigningSetupError, match="does not exist"):
        SigningSession(params, Counter())


# ----------------------------------------------------------------- frames
class _Msg:
    def __init__(self, buf: bytes) -> None:
        self.buf = buf

    def get_msgbuf(self) -> bytes:
        return self.buf

    def get_type(self) -> str:
        return "HEARTBEAT"


def test_signed_frames_pass_unsigned_wrong_key_and_replays_are_dropped_and_counted(tmp_path):
    wall, mono = [NOW_UNIX_S], [0.0]
    s = _session(tmp_path, wall, mono)
    now = s.timestamp
    accept = [s.accept(_Msg(b)) for b in (
        frame(KEY, now + 1),        # good
        frame(KEY, now + 2),        # good
        frame(KEY, now + 2),        # same timestamp again: replay
        frame(KEY, now + 1),        # older: replay
        frame(None),                # unsigned
        frame(WRONG, now + 10),     # wrong key
    )]
    assert accept == [True, True, False, False, False, False]
    c = s.verifier.counters
    assert (c["signing_good"], c["rejected_signing_replay"], c["rejected_signing_unsigned"],
            c["rejected_signing_bad_signature"]) == (2, 2, 1, 1)


def test_a_forged_frame_with_a_huge_timestamp_does_not_poison_the_stream(tmp_path):
    """pymavlink 2.4.50 records the stream's timestamp before comparing the signature; the
    firmware's C library (and this check) compare first."""
    s = _session(tmp_path, [NOW_UNIX_S], [0.0])
    now = s.timestamp
    assert s.accept(_Msg(frame(KEY, now + 1)))
    assert not s.accept(_Msg(frame(WRONG, (1 << 48) - 1)))
    assert s.accept(_Msg(frame(KEY, now + 2)))   # the genuine stream goes on
    assert s.timestamp < 1 << 47                  # and our own timestamp was not pushed


def test_a_frame_with_a_good_signature_but_one_bit_changed_is_dropped(tmp_path):
    s = _session(tmp_path, [NOW_UNIX_S], [0.0])
    buf = bytearray(frame(KEY, s.timestamp + 1))
    buf[12] ^= 0x01                               # a payload bit
    assert not s.accept(_Msg(bytes(buf)))
    assert not s.accept(_Msg(frame(KEY, s.timestamp)[:-3]))   # truncated signature
    assert s.verifier.counters["rejected_signing_bad_signature"] == 2


def test_new_streams_more_than_a_minute_behind_and_beyond_16_are_refused(tmp_path):
    s = _session(tmp_path, [NOW_UNIX_S], [0.0])
    now = s.timestamp
    assert not s.accept(_Msg(frame(KEY, now - 61 * 100_000, compid=2)))
    assert s.accept(_Msg(frame(KEY, now - 59 * 100_000, compid=3)))
    for compid in range(10, 10 + MAX_STREAMS - 1):
        assert s.accept(_Msg(frame(KEY, now + 1, compid=compid)))
    assert not s.accept(_Msg(frame(KEY, now + 1, compid=200)))
    c = s.verifier.counters
    assert (c["rejected_signing_old_timestamp"], c["rejected_signing_too_many_streams"]) == (1, 1)


def test_without_require_signed_unsigned_frames_pass_but_bad_signatures_do_not(tmp_path):
    s = _session(tmp_path, [NOW_UNIX_S], [0.0], require_signed=False)
    assert s.accept(_Msg(frame(None)))
    assert not s.accept(_Msg(frame(WRONG, s.timestamp + 1)))
    assert s.verifier.counters["signing_unsigned_accepted"] == 1


def test_our_frames_are_signed_with_our_link_id_and_a_rising_timestamp(tmp_path):
    params = SigningParams(key_file=str(key_file(tmp_path)), link_id=7,
                           timestamp_file=str(tmp_path / "ts"))
    s = SigningSession(params, Counter(), wall_clock=lambda: NOW_UNIX_S, clock=lambda: 0.0)

    class Conn:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=196)

    s.attach(Conn)
    bufs = [Conn.mav.heartbeat_encode(18, 8, 0, 0, 3).pack(Conn.mav) for _ in range(3)]
    stamps = [int.from_bytes(b[-12:-6], "little") for b in bufs]
    assert all(b[2] & 0x01 and b[-13] == 7 for b in bufs)
    assert stamps[0] == unix_to_ticks(NOW_UNIX_S) and stamps == sorted(set(stamps))
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    assert rx.decode(bytearray(bufs[0])).get_signed()   # pymavlink's own check agrees
    assert os.environ.get("MAVLINK20") == "1"


# ----------------------------------------------------------------- robustness
@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 299), st.booleans())
def test_any_bytes_get_a_verdict_never_an_exception(data, cut, signed_base):
    """Random bytes, and a genuine signed frame cut or with random bytes spliced in."""
    from companion.link.signing import FrameVerifier

    v = FrameVerifier(KEY, True, Counter(), lambda: unix_to_ticks(NOW_UNIX_S), lambda _t: None)
    base = frame(KEY if signed_base else None, unix_to_ticks(NOW_UNIX_S))
    for buf in (data, base[:cut], base[:cut] + data, b"\xfd" + data):
        assert v.verdict(buf).reason in (None, *REASONS)
        v.check(buf, "X")
    assert sum(n for k, n in v.counters.items()) == 4


def test_a_reopened_port_signs_on_from_where_the_last_one_stopped(tmp_path):
    from tests.integration.support import free_udp_port

    params = LinkParams(url=f"udpin:127.0.0.1:{free_udp_port()}", signing=SigningParams(
        key_file=str(key_file(tmp_path)), link_id=3, timestamp_file=str(tmp_path / "ts")))
    link = MavlinkLink(params)
    link.open()
    try:
        s = link._conn.mav.signing
        assert s.sign_outgoing and s.link_id == 3 and s.secret_key == KEY
        s.timestamp += 12345                        # frames sent on the first port
        used = s.timestamp
        link.close()
        link._conn = link._make_connection()       # what the reopen after a port error does
        s2 = link._conn.mav.signing
        assert s2.sign_outgoing and s2.link_id == 3 and s2.timestamp >= used
        assert TimestampStore(tmp_path / "ts").load() >= used   # close() persisted it
    finally:
        link.close()
