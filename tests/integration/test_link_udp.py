"""MavlinkLink against a pymavlink peer playing the autopilot over UDP loopback."""

from __future__ import annotations

import math
import socket
import time

import pytest

from companion.link import LinkParams, MavlinkLink
from companion.link import events as ev
from companion.link.mavlink_link import mavlink, mavutil
from companion.link.modes import px4_custom_mode
from tests.integration.support import free_udp_port


class Peer:
    """A pymavlink endpoint that talks to the link's udpin port."""

    def __init__(self, port: int, sysid: int = 1, compid: int = 1,
                 autopilot: int = mavlink.MAV_AUTOPILOT_PX4) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid,
            use_native=False,
        )
        self.autopilot = autopilot
        self.custom_mode = px4_custom_mode(6)
        self.received: list = []

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(
            mavlink.MAV_TYPE_QUADROTOR, self.autopilot,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            self.custom_mode, mavlink.MAV_STATE_ACTIVE,
        )

    def local_position(self, x: float = 1.0, vx: float = 0.5) -> None:
        self.conn.mav.local_position_ned_send(1000, x, 2.0, -3.0, vx, 0.0, 0.0)

    def attitude(self, yaw: float = 0.3) -> None:
        self.conn.mav.attitude_send(1000, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)

    def drain(self) -> None:
        while (msg := self.conn.recv_msg()) is not None:
            if msg.get_type() != "BAD_DATA":
                self.received.append(msg)

    def got(self, mtype: str) -> list:
        self.drain()
        return [m for m in self.received if m.get_type() == mtype]

    def close(self) -> None:
        self.conn.close()


def pump(link: MavlinkLink, seconds: float, *peers: Peer, every=None) -> list:
    """Poll the link for `seconds`, calling every() between polls; return all events."""
    out: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if every is not None:
            every()
        out.extend(link.poll(0.02))
        for peer in peers:
            peer.drain()
    return out


@pytest.fixture
def port() -> int:
    return free_udp_port()


@pytest.fixture
def link(port: int):
    lk = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}", link_timeout_s=0.6))
    lk.open()
    yield lk
    lk.close()


@pytest.fixture
def peer(port: int):
    p = Peer(port)
    yield p
    p.close()


def contact(link: MavlinkLink, peer: Peer) -> list:
    """Heartbeats until the link reports it is connected."""
    events: list = []
    for _ in range(50):
        peer.heartbeat()
        events.extend(pump(link, 0.05, peer))
        if link.connected:
            return events
    raise AssertionError("link never saw the peer's heartbeat")


def test_our_heartbeat_identity_and_rate(link, peer):
    peer.heartbeat()
    pump(link, 2.4, peer, every=peer.heartbeat)
    beats = [m for m in peer.got("HEARTBEAT") if m.get_srcComponent() == 196]
    assert 2 <= len(beats) <= 4, len(beats)    # 1 Hz over 2.4 s
    assert all(m.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER for m in beats)
    assert all(m.autopilot == mavlink.MAV_AUTOPILOT_INVALID for m in beats)
    assert beats[-1].get_srcSystem() == 1       # the vehicle's sysid once seen
    assert link.autopilot_kind == "px4"


def test_mavlink2_and_status_event(link, peer):
    events = contact(link, peer)
    status = [e for e in events if isinstance(e, ev.VehicleStatus)]
    assert status and status[0].armed and status[0].in_offboard_mode
    assert status[0].mode_name == "OFFBOARD"
    assert any(isinstance(e, ev.LinkStatus) and e.connected for e in events)
    pump(link, 1.1, peer)
    assert peer.conn.WIRE_PROTOCOL_VERSION == "2.0"


def test_message_intervals_requested_on_contact(link, peer):
    contact(link, peer)
    pump(link, 0.2, peer)
    cmds = peer.got("COMMAND_LONG")
    intervals = {int(c.param1): c.param2 for c in cmds
                 if c.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert intervals[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == pytest.approx(1e6 / 30)
    assert mavlink.MAVLINK_MSG_ID_ATTITUDE in intervals
    assert mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE in intervals
    assert mavlink.MAVLINK_MSG_ID_SYS_STATUS in intervals
    # PX4 refuses a HEARTBEAT interval: its HEARTBEAT is polled instead (below)
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT not in intervals
    assert all(c.target_system == 1 and c.target_component == 1 for c in cmds)


def _heartbeat_asks(port, autopilot, rate_hz, seconds=0.5):
    """(interval requested for HEARTBEAT or None, REQUEST_MESSAGE(HEARTBEAT) polls seen)."""
    lk = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}", heartbeat_request_hz=rate_hz))
    pr = Peer(port, autopilot=autopilot)
    lk.open()
    try:
        contact(lk, pr)
        pump(lk, seconds, pr)
        cmds = pr.got("COMMAND_LONG")
    finally:
        lk.close()
        pr.close()
    heartbeat = mavlink.MAVLINK_MSG_ID_HEARTBEAT
    interval = [c.param2 for c in cmds if c.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
                and int(c.param1) == heartbeat]
    polls = [c for c in cmds if c.command == mavlink.MAV_CMD_REQUEST_MESSAGE
             and int(c.param1) == heartbeat]
    return (interval[0] if interval else None), len(polls)


def test_heartbeat_asked_as_each_autopilot_answers_and_zero_means_do_not_ask(port):
    # ArduPilot honours SET_MESSAGE_INTERVAL for HEARTBEAT
    assert _heartbeat_asks(port, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 25.0) == (
        pytest.approx(1e6 / 25), 0)
    assert _heartbeat_asks(port, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0.0) == (None, 0)
    # PX4 answers it FAILED but sends one HEARTBEAT per MAV_CMD_REQUEST_MESSAGE: polled
    interval, polls = _heartbeat_asks(port, mavlink.MAV_AUTOPILOT_PX4, 25.0)
    assert interval is None and 8 <= polls <= 16  # 25 Hz over ~0.5 s
    assert _heartbeat_asks(port, mavlink.MAV_AUTOPILOT_PX4, 0.0) == (None, 0)


def test_acks_of_the_links_own_polls_are_not_passed_on(link, peer):
    contact(link, peer)
    pump(link, 0.3, peer)
    polls = [c for c in peer.got("COMMAND_LONG") if c.command == mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert polls
    for _ in polls:
        peer.conn.mav.command_ack_send(mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 1, 196)
    peer.conn.mav.command_ack_send(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 1, 196)
    acks = [e for e in pump(link, 0.2, peer) if isinstance(e, ev.CommandAck)]
    assert [a.command for a in acks] == [mavlink.MAV_CMD_COMPONENT_ARM_DISARM]


def test_odometry_from_local_position_and_attitude(link, peer):
    contact(link, peer)
    peer.attitude(yaw=0.3)
    peer.local_position(x=1.0, vx=0.5)
    odo = [e for e in pump(link, 0.3, peer) if isinstance(e, ev.Odometry)]
    assert len(odo) == 1
    assert odo[0].pos_ned_m.tolist() == pytest.approx([1.0, 2.0, -3.0])
    assert odo[0].vel_ned_m_s.tolist() == pytest.approx([0.5, 0.0, 0.0])
    assert odo[0].yaw_rad == pytest.approx(0.3)
    assert odo[0].time_s <= time.monotonic()


def test_odometry_message_rotates_body_velocity(link, peer):
    contact(link, peer)
    yaw = math.pi / 2    # facing east: body forward speed = east speed
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    peer.conn.mav.odometry_send(
        5_000_000, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
        1.0, 2.0, -3.0, q, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, [math.nan] * 21, [math.nan] * 21,
    )
    odo = [e for e in pump(link, 0.3, peer) if isinstance(e, ev.Odometry)]
    assert len(odo) == 1 and odo[0].source == "odometry"
    assert odo[0].vel_ned_m_s.tolist() == pytest.approx([0.0, 2.0, 0.0], abs=1e-5)
    assert odo[0].yaw_rad == pytest.approx(yaw, abs=1e-6)


def test_nan_odometry_rejected_and_counted(link, peer):
    contact(link, peer)
    peer.attitude()
    peer.conn.mav.local_position_ned_send(1000, math.nan, 0.0, -3.0, 0.0, 0.0, 0.0)
    peer.conn.mav.local_position_ned_send(1000, 0.0, 0.0, -3.0, math.inf, 0.0, 0.0)
    peer.conn.mav.local_position_ned_send(1000, 1e9, 0.0, -3.0, 0.0, 0.0, 0.0)
    events = pump(link, 0.3, peer)
    assert not [e for e in events if isinstance(e, ev.Odometry)]
    assert link.counters["rejected_local_position_ned"] == 3


def test_stranger_sysid_rejected_and_counted(link, peer, port):
    contact(link, peer)
    stranger = Peer(port, sysid=42, compid=1)
    try:
        peer.attitude()
        stranger.heartbeat()
        stranger.attitude()
        stranger.local_position(x=99.0)
        events = pump(link, 0.3, peer, stranger)
    finally:
        stranger.close()
    assert not [e for e in events if isinstance(e, ev.Odometry)]
    assert not [e for e in events if isinstance(e, ev.VehicleStatus) and e.sysid == 42]
    # another address: dropped before parsing, whatever it claims to be
    assert link.counters["rejected_address"] >= 3
    assert link.autopilot_sysid == 1


def _bound_peer(port: int, sysid: int, compid: int = 1) -> Peer:
    """A Peer whose socket has a fixed local address before it sends anything."""
    p = Peer(port, sysid=sysid, compid=compid)
    p.conn.port.bind(("127.0.0.1", free_udp_port()))
    return p


def test_a_stranger_address_hears_nothing_and_is_not_parsed(link, peer, port):
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.setblocking(False)
    try:
        contact(link, peer)
        # junk and a valid HEARTBEAT claiming to be the autopilot (sysid 1), from elsewhere
        spoof = Peer(port)
        spoof.conn.port = stranger
        stranger.sendto(b"junk", ("127.0.0.1", port))
        spoof.heartbeat()
        peer.received.clear()
        pump(link, 1.2, peer, every=lambda: (peer.heartbeat(),
                                             link.send_velocity_ned((0.5, 0.0, 0.0))))
        got = []
        while True:
            try:
                got.append(stranger.recv(65535))
            except BlockingIOError:
                break
        assert got == []  # neither our HEARTBEAT nor a single setpoint reached it
        assert link.counters["rejected_address"] >= 2
        assert peer.got("HEARTBEAT") and peer.got("SET_POSITION_TARGET_LOCAL_NED")
    finally:
        stranger.close()


def test_allow_peers_are_heard_and_hear_us(port):
    router = _bound_peer(port, sysid=255, compid=190)  # a GCS behind a mavlink-router
    host, rport = router.conn.port.getsockname()
    router_addr = f"{host}:{rport}"
    lk = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}", allow_peers=(router_addr,)))
    lk.open()
    autopilot = Peer(port)
    try:
        contact(lk, autopilot)
        router.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                       0, 0, mavlink.MAV_STATE_ACTIVE)
        pump(lk, 1.2, autopilot, router, every=autopilot.heartbeat)
        assert [m for m in router.got("HEARTBEAT") if m.get_srcComponent() == 196]
        assert lk.counters["rejected_address"] == 0
        assert lk.counters["rejected_stranger"] >= 1  # heard, then filtered by its sysid
    finally:
        lk.close()
        autopilot.close()
        router.close()


def test_the_autopilot_back_on_a_new_port_after_the_link_was_lost(link, peer, port):
    contact(link, peer)
    peer.close()
    events = pump(link, 1.0)
    assert not link.connected  # link_timeout_s 0.6
    rebooted = Peer(port)  # same sysid/compid, new source port
    try:
        events = contact(link, rebooted)
        assert any(isinstance(e, ev.LinkStatus) and e.connected for e in events)
        rebooted.received.clear()
        pump(link, 1.2, rebooted, every=rebooted.heartbeat)
        assert [m for m in rebooted.got("HEARTBEAT") if m.get_srcComponent() == 196]
    finally:
        rebooted.close()


def test_allow_peers_must_be_ip_and_port():
    with pytest.raises(ValueError, match="allow_peers"):
        LinkParams(allow_peers=("router.local:14550",))
    with pytest.raises(ValueError, match="allow_peers"):
        LinkParams(allow_peers=("127.0.0.1:0",))


def test_configured_sysid_ignores_other_autopilots(port):
    lk = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}", autopilot_sysid=7))
    lk.open()
    first, wanted = Peer(port, sysid=3), Peer(port, sysid=7)
    try:
        first.heartbeat()
        pump(lk, 0.2, first)
        assert lk.autopilot_sysid == 7 and not lk.connected
        wanted.heartbeat()
        pump(lk, 0.2, wanted)
        assert lk.connected and lk.autopilot_sysid == 7
    finally:
        first.close()
        wanted.close()
        lk.close()


def test_garbage_and_truncated_packets_do_not_crash(link, peer, port):
    contact(link, peer)
    peer.attitude()
    raw = peer.conn.port  # from the autopilot's own address: other senders are not parsed
    good = peer.conn.mav.local_position_ned_encode(1000, 4.0, 0.0, -3.0, 0.0, 0.0, 0.0)
    packet = good.pack(peer.conn.mav)
    for blob in (b"\x00\xff" * 40, packet[:7], packet[:-3], b"\xfd" + b"\x01" * 300,
                 bytes(range(256))):
        raw.sendto(blob, ("127.0.0.1", port))
    pump(link, 0.1, peer)
    odo: list = []
    for i in range(5):    # leftovers of a truncated datagram never eat good ones
        peer.attitude()
        peer.local_position(x=5.0 + i)
        odo += [e for e in pump(link, 0.05, peer) if isinstance(e, ev.Odometry)]
    print("bad_data", link.counters["bad_data"], "odometry after garbage", len(odo))
    assert link.counters["bad_data"] > 0
    assert len(odo) == 5 and odo[-1].pos_ned_m[0] == pytest.approx(9.0)


def test_link_lost_then_back_re_requests_streams(link, peer):
    contact(link, peer)
    pump(link, 0.1, peer)
    n_requests = len(peer.got("COMMAND_LONG"))
    events = pump(link, 1.0, peer)              # silence > link_timeout_s = 0.6
    lost = [e for e in events if isinstance(e, ev.LinkStatus)]
    assert len(lost) == 1 and not lost[0].connected and not link.connected
    events = contact(link, peer)
    back = [e for e in events if isinstance(e, ev.LinkStatus)]
    assert len(back) == 1 and back[0].connected
    pump(link, 0.2, peer)
    assert len(peer.got("COMMAND_LONG")) >= 2 * n_requests
    position_requests = [c for c in peer.got("COMMAND_LONG")
                         if c.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
                         and int(c.param1) == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
    assert len(position_requests) == 2   # asked again after the link came back


def test_command_ack_and_sending(link, peer):
    contact(link, peer)
    link.send_velocity_ned((1.0, -2.0, 0.5))
    link.send_velocity_ned((0.0, 0.0, 0.0), yaw_rate_rad_s=0.25)
    link.send_statustext("scp: engaged")
    peer.conn.mav.command_ack_send(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_DENIED,
                                   0, 0, 1, 196)
    events = pump(link, 0.3, peer)
    acks = [e for e in events if isinstance(e, ev.CommandAck)]
    assert acks and acks[0].command_name == "MAV_CMD_DO_SET_MODE"
    assert acks[0].result_name == "MAV_RESULT_DENIED"
    sp = peer.got("SET_POSITION_TARGET_LOCAL_NED")
    assert [m.type_mask for m in sp] == [0x0DC7, 0x05C7]
    assert sp[0].coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert (sp[0].vx, sp[0].vy, sp[0].vz) == pytest.approx((1.0, -2.0, 0.5))
    assert sp[1].yaw_rate == pytest.approx(0.25)
    assert peer.got("STATUSTEXT")[0].text == "scp: engaged"
    with pytest.raises(ValueError, match="finite"):
        link.send_velocity_ned((math.nan, 0.0, 0.0))


def test_obstacle_distance_decoded_and_malformed_rejected(link, peer):
    from companion.perception import ObstacleScan

    contact(link, peer)
    distances = [500] * 72
    peer.conn.mav.obstacle_distance_send(
        1_000_000, mavlink.MAV_DISTANCE_SENSOR_LASER, distances, 5, 20, 1200, 0.0, 0.0,
        mavlink.MAV_FRAME_BODY_FRD,
    )
    peer.conn.mav.obstacle_distance_send(    # increment 0 and increment_f 0: malformed
        1_000_000, mavlink.MAV_DISTANCE_SENSOR_LASER, distances, 0, 20, 1200, 0.0, 0.0,
        mavlink.MAV_FRAME_BODY_FRD,
    )
    peer.conn.mav.obstacle_distance_send(    # min > max: malformed
        1_000_000, mavlink.MAV_DISTANCE_SENSOR_LASER, distances, 5, 1300, 1200, 0.0, 0.0,
        mavlink.MAV_FRAME_BODY_FRD,
    )
    scans = [e for e in pump(link, 0.3, peer) if isinstance(e, ObstacleScan)]
    assert len(scans) == 1
    assert scans[0].ranges_m[0] == pytest.approx(5.0)
    assert link.counters["rejected_obstacle_distance"] == 2


def _sys_status(peer: Peer, present: int, health: int) -> None:
    peer.conn.mav.sys_status_send(present, present, health, 100, 16000, -1, 99, 0, 0, 0, 0,
                                  0, 0)


@pytest.mark.parametrize("autopilot, present, health, armable", [
    # PX4 never marks the pre-arm bit present, only healthy when the mode can arm
    (mavlink.MAV_AUTOPILOT_PX4, 0x300402D, 0x3320C83F, True),
    (mavlink.MAV_AUTOPILOT_PX4, 0x300402D, 0x2320C83F, False),
    # ArduPilot marks it present and reports it in health
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_SYS_STATUS_PREARM_CHECK, 0, False),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_SYS_STATUS_PREARM_CHECK,
     mavlink.MAV_SYS_STATUS_PREARM_CHECK, True),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, mavlink.MAV_SYS_STATUS_PREARM_CHECK, None),
])
def test_prearm_bit_read_as_each_autopilot_reports_it(port, autopilot, present, health, armable):
    lk = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}"))
    lk.open()
    peer = Peer(port, autopilot=autopilot)
    try:
        contact(lk, peer)
        _sys_status(peer, present, health)
        healths = [e for e in pump(lk, 0.2, peer) if isinstance(e, ev.Health)]
    finally:
        peer.close()
        lk.close()
    assert healths and healths[-1].armable is armable


def _unknown_frame(msgid: int, sysid: int, compid: int, payload: bytes = b"\x01\x02\x03") -> bytes:
    """A MAVLink 2 frame with a message id outside the ardupilotmega dialect."""
    header = bytes([mavlink.PROTOCOL_MARKER_V2, len(payload), 0, 0, 7, sysid, compid,
                    msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    return header + payload + b"\x00\x00"


def test_unknown_message_ids_from_the_autopilot_are_not_strangers(link, peer, port):
    contact(link, peer)
    raw = peer.conn.port  # the autopilot's own address
    for msgid in (8, 380, 411, 436):
        raw.sendto(_unknown_frame(msgid, 1, 1), ("127.0.0.1", port))
    raw.sendto(_unknown_frame(411, 42, 1), ("127.0.0.1", port))
    pump(link, 0.2, peer)
    assert link.counters["unknown_message_id"] == 4
    assert link.counters["rejected_stranger"] == 1


def test_a_sensor_on_its_own_component_keeps_its_own_clock(port):
    # scp-sim proxy (or a LiDAR behind mavlink-router) stamps scans with its own time since
    # start; here 0.6 s behind the autopilot's boot time, as seen on ArduCopter SITL: its
    # scans must still be fresh. The LiDAR sends from its own address, listed in allow_peers.
    from companion.perception import ObstacleScan

    lidar = _bound_peer(port, sysid=1, compid=158)
    host, lidar_port = lidar.conn.port.getsockname()
    link = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}",
                                  allow_peers=(f"{host}:{lidar_port}",)))
    link.open()
    peer = Peer(port)
    contact(link, peer)
    t0 = time.monotonic()
    scans = []
    try:
        for _ in range(5):
            since_s = time.monotonic() - t0  # both clocks advance with real time
            peer.attitude()
            peer.conn.mav.local_position_ned_send(int(100_000 + 1e3 * since_s), 0, 0, -1, 0, 0,
                                                  0)
            lidar.conn.mav.obstacle_distance_send(
                int(99_400_000 + 1e6 * since_s), mavlink.MAV_DISTANCE_SENSOR_LASER, [500] * 72,
                5, 20, 1200, 0.0, 0.0, mavlink.MAV_FRAME_BODY_FRD)
            sent_s = time.monotonic()
            scans = [e for e in pump(link, 0.05, peer, lidar) if isinstance(e, ObstacleScan)]
    finally:
        lidar.close()
        peer.close()
        link.close()
    assert scans and abs(scans[-1].time_s - sent_s) < 0.05


def test_ground_station_messages_reach_a_pymavlink_listener(link, peer):
    # what companion.gcs sends, as a pymavlink peer on loopback receives it
    contact(link, peer)
    link.send_statustext("scp: FLYING wp 2/5, 12.3 m to go (engaged)")
    link.send_named_value_float("scp_wp_m", 12.25)
    link.system_status = mavlink.MAV_STATE_CRITICAL
    pump(link, 1.3, peer, every=peer.heartbeat)
    (text,) = peer.got("STATUSTEXT")
    assert text.text == "scp: FLYING wp 2/5, 12.3 m to go (engaged)"
    (value,) = peer.got("NAMED_VALUE_FLOAT")
    assert (value.name, value.value) == ("scp_wp_m", pytest.approx(12.25))
    ours = [h for h in peer.got("HEARTBEAT") if h.get_srcComponent() == 196]
    assert ours and ours[-1].system_status == mavlink.MAV_STATE_CRITICAL
    assert ours[-1].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    with pytest.raises(ValueError, match="10 characters"):
        link.send_named_value_float("much_too_long", 1.0)
