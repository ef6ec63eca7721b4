"""scp-sim proxy between an "autopilot" (scp-sim PX4 in an empty world) and a companion
(pymavlink): HEARTBEATs and ACKs are forwarded unchanged both ways, and the proxy adds
OBSTACLE_DISTANCE cast from its own forest at the autopilot's reported pose."""

import json
import time

from tests.integration.support import (
    SimProcess,
    client,
    command,
    free_udp_port,
    wait_msg,
)

PROXY_COMPID = 158


def received(conn, seconds: float) -> list:
    """Everything the companion side gets in the next ``seconds``."""
    out, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is not None:
            out.append(m)
    return out


def proxied(tmp_path, autopilot_world, proxy_world, autopilot):
    """(companion connection, record path, proxy, autopilot): an scp-sim autopilot in
    ``autopilot_world`` behind ``scp-sim proxy`` casting scans from ``proxy_world``, both
    started (the proxy first), to be used as context managers that stop them."""
    p_ap, p_comp = free_udp_port(), free_udp_port()
    record = tmp_path / "proxy.json"
    ap_args = ["--world", str(autopilot_world), "--autopilot", autopilot, "--connect",
               f"udpout:127.0.0.1:{p_ap}", "--boot-time", "0.5"]
    px_args = ["proxy", "--world", str(proxy_world), "--autopilot-url",
               f"udpin:127.0.0.1:{p_ap}", "--companion-url", f"udpout:127.0.0.1:{p_comp}",
               "--record", str(record)]
    return (client(p_comp), record, SimProcess(px_args, tmp_path / "proxy.log"),
            SimProcess(ap_args, tmp_path / "ap.log"))


def test_proxy_forwards_and_adds_forest_scans(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("name: empty\ncylinders: []\nstart: [0.0, 0.0, 1.5]\ngoal: [18.0, 0.0, 1.5]\n")
    forest = tmp_path / "ring.yaml"  # one trunk 3 m ahead (north) of the start, one 2 m east
    forest.write_text("name: ring\ncylinders:\n  - [3.5, 0.0, 0.5]\n  - [0.0, 2.5, 0.5]\n"
                      "start: [0.0, 0.0, 1.5]\ngoal: [0.0, -10.0, 1.5]\n")
    comp, record, proxy, ap = proxied(tmp_path, empty, forest, "px4")
    with proxy, ap:
        hb = wait_msg(comp, "HEARTBEAT", 8.0, lambda m: m.get_srcComponent() == 1)
        assert hb.autopilot == 12 and hb.get_srcSystem() == 1
        # the autopilot's own (empty-world) scan is forwarded unchanged: nothing anywhere
        own = wait_msg(comp, "OBSTACLE_DISTANCE", 3.0, lambda m: m.get_srcComponent() == 1)
        assert set(own.distances) == {own.max_distance + 1}
        scan = wait_msg(comp, "OBSTACLE_DISTANCE", 3.0,
                        lambda m: m.get_srcComponent() == PROXY_COMPID)
        assert scan.frame == 12 and scan.get_srcSystem() == 1
        yaw_sectors = scan.distances
        hits = {i: d for i, d in enumerate(yaw_sectors) if d <= scan.max_distance}
        # the autopilot reports yaw 0 (it faces its own world's goal, north): the north trunk
        # is ahead (sector 0) at 3.5 - 0.5 = 3.0 m, the east trunk right (sector 18) at 2.0 m
        assert hits[0] == 300 and hits[18] == 200
        # commands go through to the autopilot and the ACK comes back
        ack = command(comp, 512, 148)
        assert ack.result == 0 and ack.get_srcSystem() == 1
        wait_msg(comp, "AUTOPILOT_VERSION", 3.0)
        for _ in range(15):  # position reports the proxy has seen (and recorded) too
            wait_msg(comp, "LOCAL_POSITION_NED", 2.0)
        assert proxy.alive() and ap.alive()
        # the stand-in's truth stream, which the proxy asked for, is kept from the companion
        assert not [m for m in received(comp, 1.0) if m.get_type() == "HIL_STATE_QUATERNION"]
    rec = json.loads(record.read_text())
    assert rec["summary"]["samples"] > 10 and rec["summary"]["collisions"] == 0
    assert 1.0 < rec["summary"]["min_clearance_m"] < 2.0  # 2.5 - 0.5 trunk - 0.3 body = 1.7
    # placed by the SITL's truth, as on PX4 SITL; the stand-in's estimate is its truth
    assert rec["summary"]["position_source"] == "HIL_STATE_QUATERNION"
    assert rec["summary"]["estimate_error_m"]["max"] < 0.05
    assert "Traceback" not in proxy.log_text() + ap.log_text()


def test_proxy_places_an_ardupilot_by_sim_state(tmp_path):
    """ArduPilot streams nothing unasked: the proxy's own SIM_STATE request places it."""
    forest = tmp_path / "one.yaml"
    forest.write_text("name: one\ncylinders:\n  - [0.0, 2.5, 0.5]\n"
                      "start: [0.0, 0.0, 1.5]\ngoal: [10.0, 0.0, 1.5]\n")
    comp, record, proxy, ap = proxied(tmp_path, forest, forest, "ardupilot")
    with proxy, ap:
        wait_msg(comp, "HEARTBEAT", 8.0, lambda m: m.get_srcComponent() == 1)
        scan = wait_msg(comp, "OBSTACLE_DISTANCE", 5.0,
                        lambda m: m.get_srcComponent() == PROXY_COMPID)
        assert min(scan.distances) == 200  # the trunk east, 2.5 - 0.5 m
        seen = [m.get_type() for m in received(comp, 1.0)]
        assert "SIM_STATE" not in seen and "COMMAND_ACK" not in seen
        assert proxy.alive() and ap.alive()
    rec = json.loads(record.read_text())
    assert rec["summary"]["position_source"] == "SIM_STATE"
    assert rec["summary"]["samples"] > 20
    assert "Traceback" not in proxy.log_text() + ap.log_text()
