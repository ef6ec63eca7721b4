"""scp-sim proxy places the vehicle where the SITL says it truly is (HIL_STATE_QUATERNION on
PX4, SIM_STATE on ArduPilot, about GPS_GLOBAL_ORIGIN), keeps that stream and the answers to
its own requests from the companion, and falls back to the estimate when the truth stops."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.geodesy import lat_lon_to_ne_m, ned_to_lat_lon_deg
from sim_bridge.mavlink.proxy import Proxy, ProxyParams
from sim_bridge.mavlink.truth import Origin, truth_pose
from sim_bridge.physics.lidar import LidarParams
from sim_bridge.physics.world import World

LAT0, LON0, ALT0 = 47.3977428, 8.5455954, 489.423  # PX4 SITL's EKF origin (probed)
PX4, APM = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def decoded(build, sysid: int = 1, compid: int = 1):
    """A message as the proxy's link hands it over: packed by (sysid, compid), parsed."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    buf = build(mav).pack(mav)
    return mavlink.MAVLink(None).decode(bytearray(buf))


def hil_state(north: float, east: float, up: float, yaw: float, projection: str = "aeqd"):
    lat, lon = ned_to_lat_lon_deg(north, east, LAT0, LON0, projection)
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    return lambda m: m.hil_state_quaternion_encode(
        0, q, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), round((ALT0 + up) * 1e3),
        100, -50, 0, 0, 0, 0, 0, 0)


def sim_state(north: float, east: float, up: float, yaw: float):
    lat, lon = ned_to_lat_lon_deg(north, east, LAT0, LON0, "equirect")
    lat7, lon7 = round(lat * 1e7), round(lon * 1e7)
    return lambda m: m.sim_state_encode(1, 0, 0, 0, 0, 0, yaw, 0, 0, 0, 0, 0, 0, float(lat7),
                                        float(lon7), ALT0 + up, 0, 0, 1.0, -0.5, 0.0,
                                        lat7, lon7)


ORIGIN = lambda m: m.gps_global_origin_encode(  # noqa: E731
    round(LAT0 * 1e7), round(LON0 * 1e7), round(ALT0 * 1e3), 0)


@pytest.mark.parametrize("projection", ["aeqd", "equirect"])
def test_projection_inverts(projection):
    lat, lon = ned_to_lat_lon_deg(35.2, -61.7, LAT0, LON0, projection)
    north, east = lat_lon_to_ne_m(lat, lon, LAT0, LON0, projection)
    assert north == pytest.approx(35.2, abs=1e-6) and east == pytest.approx(-61.7, abs=1e-6)


def test_truth_pose_of_each_firmware():
    origin = Origin(LAT0, LON0, ALT0)
    px4 = truth_pose(decoded(hil_state(12.0, -3.0, 1.5, 0.7)), origin, PX4)
    np.testing.assert_allclose(px4.pos_ned_m, [12.0, -3.0, -1.5], atol=0.02)  # degE7, mm
    np.testing.assert_allclose(px4.vel_ned_m_s, [1.0, -0.5, 0.0])  # cm/s
    assert px4.yaw_rad == pytest.approx(0.7, abs=1e-6)
    apm = truth_pose(decoded(sim_state(12.0, -3.0, 1.5, -2.0)), origin, APM)
    np.testing.assert_allclose(apm.pos_ned_m, [12.0, -3.0, -1.5], atol=0.02)
    np.testing.assert_allclose(apm.vel_ned_m_s, [1.0, -0.5, 0.0])
    assert apm.yaw_rad == pytest.approx(-2.0, abs=1e-6)


def test_an_unset_origin_is_none():
    assert Origin.from_msg(decoded(lambda m: m.gps_global_origin_encode(0, 0, 0, 0))) is None
    assert Origin.from_msg(decoded(ORIGIN)).lat_deg == pytest.approx(LAT0)


class FakeLink:
    def __init__(self) -> None:
        self.inbox: list = []
        self.sent: list = []

    def recv(self) -> list:
        out, self.inbox = self.inbox, []
        return out

    def write(self, buf: bytes) -> None:
        self.sent.append(mavlink.MAVLink(None).decode(bytearray(buf)))


def proxy_with(autopilot: int, truth: bool = True) -> tuple[Proxy, FakeLink, FakeLink]:
    world = World(name="one", cylinders=np.array([[0.0, 3.0, 0.5]]),
                  start=np.array([0.0, 0.0, 1.5]), goal=np.array([20.0, 0.0, 1.5]))
    ap, comp = FakeLink(), FakeLink()
    proxy = Proxy(world, ap, comp, ProxyParams(truth=truth), LidarParams(),
                  np.random.default_rng(0))
    ap.inbox.append(decoded(lambda m: m.heartbeat_encode(2, autopilot, 0, 0, 4)))
    proxy.step_once(0.0)
    return proxy, ap, comp


def estimate(north: float, east: float):
    return lambda m: m.local_position_ned_encode(0, north, east, -1.5, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("autopilot,truth_msg", [(PX4, hil_state), (APM, sim_state)])
def test_the_proxy_places_the_vehicle_by_the_truth(autopilot, truth_msg):
    proxy, ap, comp = proxy_with(autopilot)
    asked = [(m.command, m.param1) for m in ap.sent if m.get_type() == "COMMAND_LONG"]
    want = (mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION if autopilot == PX4
            else mavlink.MAVLINK_MSG_ID_SIM_STATE)
    assert (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, want) in asked
    assert (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) in asked
    assert all(m.get_srcComponent() == 158 for m in ap.sent)
    ap.inbox += [decoded(estimate(0.0, 0.0)), decoded(ORIGIN),
                 decoded(lambda m: m.gps_global_origin_encode(0, 0, 0, 0)),
                 decoded(lambda m: m.command_ack_encode(511, 0, 0, 0, 1, 158))]
    proxy.step_once(0.1)
    assert proxy.record.meta["position_source"] == "estimate"
    # the truth: 0.25 m east of the estimate, 0.25 m nearer the trunk at east 3.0 - 0.5
    ap.inbox += [decoded(truth_msg(0.0, 0.25, 1.5, 0.0)), decoded(estimate(0.0, 0.0))]
    proxy.step_once(0.2)
    assert proxy.record.meta["position_source"] in ("HIL_STATE_QUATERNION", "SIM_STATE")
    np.testing.assert_allclose(proxy.pos_ned_m[:2], [0.0, 0.25], atol=0.02)
    assert proxy.record.min_clearance_m == pytest.approx(3.0 - 0.5 - 0.25 - 0.3, abs=0.02)
    proxy.finish()
    assert proxy.record.summary()["estimate_error_m"]["median"] == pytest.approx(0.25, abs=0.02)
    # neither the truth nor the ACK aimed at the proxy reach the companion; the rest does
    kinds = [m.get_type() for m in comp.sent if m.get_srcComponent() == 1]
    assert "HIL_STATE_QUATERNION" not in kinds and "SIM_STATE" not in kinds
    assert "COMMAND_ACK" not in kinds and kinds.count("LOCAL_POSITION_NED") == 2
    assert kinds.count("GPS_GLOBAL_ORIGIN") == 2
    assert proxy.kept_back == 2
    # no truth for longer than truth_stale_s: the estimate again, and the proxy asks again
    ap.sent.clear()
    ap.inbox.append(decoded(estimate(1.0, 0.0)))
    proxy.step_once(1.0)
    assert proxy.record.meta["position_source"] == "estimate"
    assert proxy.pos_ned_m[0] == pytest.approx(1.0)
    assert any(m.get_type() == "COMMAND_LONG" for m in ap.sent)


def test_with_truth_off_the_proxy_asks_nothing_and_forwards_all():
    proxy, ap, comp = proxy_with(PX4, truth=False)
    ap.inbox += [decoded(ORIGIN), decoded(hil_state(0.0, 0.25, 1.5, 0.0)),
                 decoded(estimate(0.0, 0.0))]
    proxy.step_once(0.1)
    assert not [m for m in ap.sent if m.get_type() == "COMMAND_LONG"]
    assert proxy.record.meta["position_source"] == "estimate"
    assert "HIL_STATE_QUATERNION" in [m.get_type() for m in comp.sent]
