"""The mission download (client side of the MAVLink mission protocol) and the items it
turns into waypoints, on the fake link: retries, timeouts, refusals, re-upload detection."""

from __future__ import annotations

import math

import pytest

from companion.link import FakeLink
from companion.link import events as ev
from companion.mission.download import DownloadParams, MissionDownload, MissionWatch
from companion.mission.items import MissionRefused, mission_from_items


def item(seq: int, command: int = 16, frame: int = 6, lat: float = 47.3978, lon: float = 8.5456,
         alt: float = 2.0, radius: float = 0.0) -> ev.MissionItem:
    return ev.MissionItem(0.0, seq, frame, command, (0.0, radius, 0.0, math.nan),
                          round(lat * 1e7), round(lon * 1e7), alt)


def sent(link: FakeLink) -> list[tuple[str, int]]:
    return [(m.fields["kind"], m.fields["seq"]) for m in link.missions()]


def test_download_requests_each_item_then_acks():
    link = FakeLink()
    d = MissionDownload(link, 0.0)
    d.handle(ev.MissionCount(0.01, 2), 0.01)
    d.handle(item(0), 0.02)
    d.handle(item(0), 0.02)  # a duplicate is ignored
    d.handle(item(1), 0.03)
    assert d.done and d.error is None and [i.seq for i in d.items] == [0, 1]
    assert sent(link) == [("request_list", 0), ("request_int", 0), ("request_int", 1),
                          ("ack", 0)]
    assert d.duration_s == pytest.approx(0.03)


def test_download_retries_then_fails_and_cancels():
    link = FakeLink()
    d = MissionDownload(link, 0.0, DownloadParams(timeout_s=1.0, retries=2))
    d.handle(ev.MissionCount(0.1, 3), 0.1)
    d.handle(item(0), 0.2)
    for t in (1.0, 1.3, 2.3, 3.3, 4.3):
        d.tick(t)
    assert d.error == "no item 1 after 3 requests (1 s each)"
    assert sent(link)[-1] == ("ack", 0) and link.missions()[-1].fields["result"] == 15
    assert sent(link).count(("request_int", 1)) == 3


def test_count_of_60000_is_refused_before_any_item():
    link = FakeLink()
    d = MissionDownload(link, 0.0)
    d.handle(ev.MissionCount(0.1, 60000), 0.1)
    assert d.error == "MISSION_COUNT 60000 is more than 500 items"
    assert sent(link) == [("request_list", 0), ("ack", 0)]
    assert link.missions()[-1].fields["result"] == 4  # NO_SPACE


def test_autopilot_error_ack_ends_the_download():
    d = MissionDownload(FakeLink(), 0.0)
    d.handle(ev.MissionCount(0.1, 3), 0.1)
    d.handle(ev.MissionAck(0.2, 13, "MAV_MISSION_INVALID_SEQUENCE"), 0.2)
    assert d.error == "autopilot ended the download at item 0: INVALID_SEQUENCE"


def test_other_mission_types_are_ignored():
    d = MissionDownload(FakeLink(), 0.0)
    d.handle(ev.MissionCount(0.1, 5, mission_type=1), 0.1)  # a fence count
    assert d.count is None and not d.done


def test_watch_downloads_again_when_px4_announces_a_new_mission_id():
    link = FakeLink()
    w = MissionWatch(link, poll_s=None)
    w.handle(ev.MissionCurrent(0.0, 0, 3, 111), 0.0)
    w.tick(0.0)
    w.handle(ev.MissionCount(0.1, 1), 0.1)
    w.handle(item(0), 0.1)
    assert w.tick(0.2) is not None
    w.handle(ev.MissionCurrent(1.0, 0, 3, 111), 1.0)
    assert w.tick(1.1) is None and w.download is None
    w.handle(ev.MissionCurrent(2.0, 0, 3, 222), 2.0)  # same count, new CRC: re-upload
    w.tick(2.0)
    assert w.download is not None


def test_watch_polls_on_ardupilot_and_reports_only_changes():
    link = FakeLink()
    w = MissionWatch(link, poll_s=2.0)
    w.tick(0.0)
    w.handle(ev.MissionCount(0.1, 2), 0.1)
    w.handle(item(0), 0.1)
    w.handle(item(1), 0.1)
    assert len(w.tick(0.2)) == 2
    w.tick(2.3)  # the poll
    w.handle(ev.MissionCount(2.4, 2), 2.4)
    w.handle(item(0), 2.4)
    w.handle(item(1), 2.4)
    assert w.tick(2.5) is None  # the same mission (NaN params compare equal)
    w.tick(4.6)
    w.handle(ev.MissionCount(4.7, 2), 4.7)
    w.handle(item(0), 4.7)
    w.handle(item(1, lat=47.3979), 4.7)
    assert w.tick(4.8) is not None


def test_items_to_waypoints_px4_and_ardupilot_home():
    items = [item(0, command=22, alt=2.0), item(1, radius=1.5), item(2, alt=2.5),
             item(3, command=21, lat=0.0, lon=0.0)]  # land here
    px4 = mission_from_items(items, "px4")
    assert len(px4.waypoints) == 2 and px4.on_arrival == "land" and px4.first_seq == 0
    assert px4.waypoints[0].acceptance_radius_m == 1.5
    assert px4.waypoints[1].acceptance_radius_m is None and px4.waypoints[1].alt_m == 2.5
    home = ev.MissionItem(0.0, 0, 0, 16, (0, 0, 0, 0), -353632621, 1491652374, 584.09)
    ap = mission_from_items([home, *items[1:3], item(3, command=20)], "ardupilot")
    assert len(ap.waypoints) == 2 and ap.on_arrival == "return" and ap.first_seq == 1
    there = mission_from_items([item(0), item(1, command=21, lat=47.3979)], "px4")
    assert len(there.waypoints) == 2 and there.waypoints[1].lat_deg == 47.3979  # land there


@pytest.mark.parametrize("items, message", [
    ([item(0), ev.MissionItem(0.0, 1, 2, 178, (1, 2, -1, 0), 0, 0, 0.0), item(2)],
     "item 1 DO_CHANGE_SPEED: not flown by the companion"),
    ([item(0, frame=0)], "item 0 NAV_WAYPOINT: frame MAV_FRAME_GLOBAL"),
    ([item(0, lat=0.0, lon=0.0)], "item 0 NAV_WAYPOINT: no lat/lon"),
    ([item(0, command=21), item(1)], "item 0 NAV_LAND: only as the last item"),
    ([item(0), item(1, command=22)], "item 1 NAV_TAKEOFF: a takeoff after the first"),
    ([item(0, alt=900.0)], "item 0 NAV_WAYPOINT: alt_m must be in"),
    ([], "the autopilot's mission has no NAV_WAYPOINT"),  # EmptyMission, a MissionRefused
])
def test_items_refused_naming_the_item(items, message):
    with pytest.raises(MissionRefused, match=message):
        mission_from_items(items, "px4")
