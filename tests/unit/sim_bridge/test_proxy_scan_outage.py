"""scp-sim proxy's --scan-outage: no scans for DUR s from AT s after the companion's first
setpoint, on the proxy's clock; before the first setpoint no outage ever starts."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.proxy import Proxy, ProxyParams
from sim_bridge.physics.lidar import LidarParams
from sim_bridge.physics.world import World
from tests.unit.sim_bridge.test_proxy_truth import FakeLink, decoded, estimate


def setpoint(m):
    return m.set_position_target_local_ned_encode(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0xFC7,
                                                  0, 0, 0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0)


def scans_at(proxy: Proxy, comp: FakeLink, t: float) -> int:
    comp.sent.clear()
    proxy.step_once(t)
    return sum(m.get_type() == "OBSTACLE_DISTANCE" for m in comp.sent)


def test_scans_stop_for_the_outage_after_the_first_setpoint():
    world = World(name="one", cylinders=np.array([[0.0, 3.0, 0.5]]),
                  start=np.array([0.0, 0.0, 1.5]), goal=np.array([20.0, 0.0, 1.5]))
    ap, comp = FakeLink(), FakeLink()
    proxy = Proxy(world, ap, comp, ProxyParams(truth=False, scan_outage_at_s=2.0,
                                               scan_outage_s=1.0),
                  LidarParams(), np.random.default_rng(0))
    ap.inbox += [decoded(lambda m: m.heartbeat_encode(2, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 4)),
                 decoded(estimate(0.0, 0.0))]
    proxy.step_once(0.0)
    assert scans_at(proxy, comp, 5.0) == 1  # no setpoint yet: no outage
    comp.inbox.append(decoded(setpoint, 255, 190))
    assert scans_at(proxy, comp, 10.0) == 1  # the first setpoint: the window is 12 to 13
    assert scans_at(proxy, comp, 11.9) == 1
    assert scans_at(proxy, comp, 12.0) == 0 and scans_at(proxy, comp, 12.9) == 0
    comp.inbox.append(decoded(setpoint, 255, 190))  # later setpoints do not move it
    assert scans_at(proxy, comp, 13.0) == 1
    events = [(e["time_s"], e["text"]) for e in proxy.record.to_dict()["events"]
              if e["kind"] == "scan_outage"]
    assert events == [(12.0, "start"), (13.0, "end")]


@pytest.mark.parametrize("field", ["scan_outage_at_s", "scan_outage_s"])
def test_a_negative_outage_is_refused(field):
    with pytest.raises(ValueError, match=field):
        ProxyParams(**{field: -1.0})
