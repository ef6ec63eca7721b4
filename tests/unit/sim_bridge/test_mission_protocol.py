"""scp-sim's mission protocol in process, per personality (the firmware facts are checked
against the SITL builds by tests/conformance): upload as a GCS, download as the companion,
ArduPilot's home item 0, MISSION_CURRENT's mission_id, the ACK types of bad input."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink import inbound
from sim_bridge.sitl import mission_client
from tests.unit.sim_bridge.test_mavlink_personality import GCS, _make, _msg

COMP = mavlink.MAVLink(None, srcSystem=1, srcComponent=196)
ITEMS = mission_client.waypoint_items([(4.5, 2.2, 1.5), (11.0, -1.5, 2.0)], 47.397742,
                                      8.545594, "aeqd")


def comp(m):
    return mavlink.MAVLink(None).decode(bytearray(m.pack(COMP)))


def types(replies):
    return [r.msg.get_type() for r in replies]


def upload(ap, items, t=1.0):
    out = inbound.handle(ap, _msg(GCS.mission_count_encode(1, 1, len(items), 0)), t)
    for seq, (fr, cmd, p1, p2, p3, p4, x, y, z) in enumerate(items):
        out = inbound.handle(ap, _msg(GCS.mission_item_int_encode(
            1, 1, seq, fr, cmd, 0, 1, p1, p2, p3, p4, x, y, z, 0)), t)
    return out


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_upload_then_download(kind):
    ap = _make(kind)
    ap.update(1.0)
    home = kind == "ardupilot"
    items = ([(0, 16, 0, 0, 0, 0, 0, 0, 0.0)] if home else []) + ITEMS
    done = upload(ap, items)
    assert types(done)[0] == "MISSION_ACK" and done[0].msg.type == 0
    texts = [r.msg.text for r in done if r.msg.get_type() == "STATUSTEXT"]
    assert texts == (["Flight plan received"] if home else [])
    count = inbound.handle(ap, comp(COMP.mission_request_list_encode(1, 1, 0)), 1.1)
    assert count[0].msg.count == len(items)
    got = [inbound.handle(ap, comp(COMP.mission_request_int_encode(1, 1, s, 0)), 1.1)[0].msg
           for s in range(len(items))]
    wps = got[1:] if home else got
    assert [(w.x, w.y, w.z) for w in wps] == [(i[6], i[7], i[8]) for i in ITEMS]
    assert [w.frame for w in wps] == [3 if home else 6] * 2
    assert [w.param2 for w in wps] == ([0.0, 0.0] if home else pytest.approx([0.8, 0.8]))
    if home:
        assert got[0].frame == 0 and got[0].x == round(ap.params.home_lat_deg * 1e7)
    current = ap.mission.current_message()
    assert current.total == len(ITEMS)
    mid = mission_client.mission_id(mavlink.MAVLink(None).decode(bytearray(
        current.pack(mavlink.MAVLink(None, 1, 1)))))
    assert (mid is None) == home and (home or mid != 0)


def test_px4_mission_id_changes_with_a_reupload_of_as_many_items():
    ap = _make("px4")
    upload(ap, ITEMS)
    first = ap.mission.mission_id
    moved = [(*i[:6], i[6] + 10, *i[7:]) for i in ITEMS]
    upload(ap, moved, 2.0)
    assert ap.mission.mission_id not in (0, first)


def test_bad_input_answers():
    px4, ap = _make("px4"), _make("ardupilot")
    big = inbound.handle(ap, _msg(GCS.mission_count_encode(1, 1, 60000, 0)), 1.0)
    assert big[0].msg.type == mavlink.MAV_MISSION_NO_SPACE
    assert types(inbound.handle(px4, _msg(GCS.mission_count_encode(1, 1, 60000, 0)), 1.0)) == [
        "MISSION_REQUEST"]
    # the ground station goes silent: Copter cancels after 8 s, PX4 gives up after 5 s
    ap2 = _make("ardupilot")
    inbound.handle(ap2, _msg(GCS.mission_count_encode(1, 1, 3, 0)), 1.0)
    assert [m.get_type() for m in ap2.mission.tick(2.1)] == ["MISSION_REQUEST"]
    out = ap2.mission.tick(9.5)
    assert out[0].get_type() == "MISSION_ACK" and out[0].type == 15
    bad = list(ITEMS[0])
    bad[0] = 99
    done = upload(px4, [tuple(bad)])
    assert done[0].msg.type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    assert math.isnan(ITEMS[0][5])
