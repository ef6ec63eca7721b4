"""scp-sim's signed autopilot (sim_bridge.mavlink.signing): the key file, what ArduPilot and
newer PX4 let through unsigned, the signature-first check, replays and stale streams."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.signing import (
    NEW_STREAM_WINDOW,
    AutopilotSigning,
    SigningKeyError,
    load_key,
)

KEY = bytes(range(1, 33))
WRONG = bytes(32)


def _mav(key: bytes | None, ticks: int, compid: int = 196) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = ticks
    return mav


def _command(key: bytes | None, ticks: int = 0) -> bytes:
    mav = _mav(key, ticks)
    return mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav)


def _radio_status() -> bytes:
    mav = _mav(None, 0, compid=68)
    return mav.radio_status_encode(200, 190, 100, 20, 10, 0, 0).pack(mav)


def test_key_file_hex_and_private(tmp_path):
    path = tmp_path / "k"
    path.write_text(KEY.hex() + "\n")
    path.chmod(0o600)
    assert load_key(path) == KEY
    path.chmod(0o644)
    with pytest.raises(SigningKeyError, match="chmod 600"):
        load_key(path)
    path.chmod(0o600)
    path.write_bytes(KEY)
    with pytest.raises(SigningKeyError, match="64 hex digits"):
        load_key(path)
    with pytest.raises(SigningKeyError, match="No such file"):
        load_key(tmp_path / "missing")


def test_ardupilot_drops_unsigned_wrong_and_replayed_but_takes_radio_status():
    s = AutopilotSigning(KEY, "ardupilot")
    now = s.timestamp
    assert s.reason(_command(None), 76) == "unsigned"
    assert s.reason(_command(WRONG, now + 5), 76) == "bad_signature"
    assert s.reason(_command(KEY, now + 5), 76) is None
    assert s.reason(_command(KEY, now + 5), 76) == "replay"
    assert s.reason(_command(KEY, now + 6), 76) is None
    assert s.reason(_radio_status(), mavlink.MAVLINK_MSG_ID_RADIO_STATUS) is None
    assert s.reason(_radio_status(), mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE) == "unsigned"


def test_px4_personality_lets_adsb_and_collision_through_unsigned():
    s = AutopilotSigning(KEY, "px4")
    for msg_id in (mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE,
                   mavlink.MAVLINK_MSG_ID_COLLISION):
        assert s.reason(_command(None), msg_id) is None
    assert s.reason(_command(None), 76) == "unsigned"


def test_a_forged_huge_timestamp_does_not_block_the_genuine_stream_and_old_streams_fail():
    s = AutopilotSigning(KEY)
    now = s.timestamp
    assert s.reason(_command(WRONG, (1 << 48) - 1), 76) == "bad_signature"
    assert s.reason(_command(KEY, now + 1), 76) is None
    stale = _mav(KEY, now - NEW_STREAM_WINDOW - 100, compid=50)
    buf = stale.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(stale)
    assert s.reason(buf, 76) == "old_timestamp"


def test_attach_signs_every_frame_with_the_links_id_and_a_valid_peer_raises_our_timestamp():
    s = AutopilotSigning(KEY)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    s.attach(mav, link_id=3)
    buf = mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)
    assert buf[2] & 0x01 and buf[-13] == 3
    ahead = s.timestamp + 10 * NEW_STREAM_WINDOW
    assert s.reason(_command(KEY, ahead), 76) is None
    assert mav.signing.timestamp >= ahead
