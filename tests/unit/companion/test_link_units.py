"""Link building blocks without sockets: events, modes, boot clock, params, FakeLink."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.link import FakeLink, LinkParams
from companion.link import events as ev
from companion.link.modes import (
    is_offboard_mode,
    mode_name,
    px4_custom_mode,
    px4_main_sub,
)
from companion.link.params import parse_serial_url
from companion.link.timesync import BootClock


def odo(**kw) -> ev.Odometry:
    base = dict(time_s=1.0, pos_ned_m=(1, 2, -3), vel_ned_m_s=(0, 0, 0), yaw_rad=0.0,
                source="local_position_ned")
    return ev.Odometry(**{**base, **kw})


def test_odometry_is_frozen_read_only_and_wrapped():
    o = odo(yaw_rad=3 * math.pi / 2)
    assert o.yaw_rad == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError):
        o.pos_ned_m[0] = 5.0
    with pytest.raises(AttributeError):
        o.time_s = 2.0


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"pos_ned_m": (math.nan, 0, 0)}, "pos_ned_m"),
        ({"vel_ned_m_s": (0, math.inf, 0)}, "vel_ned_m_s"),
        ({"pos_ned_m": (1e7, 0, 0)}, "pos_ned_m"),
        ({"vel_ned_m_s": (500, 0, 0)}, "vel_ned_m_s"),
        ({"pos_ned_m": (1, 2)}, "pos_ned_m"),
        ({"yaw_rad": math.nan}, "yaw_rad"),
        ({"time_s": math.inf}, "time_s"),
        ({"source": "gps"}, "source"),
    ],
)
def test_odometry_rejects_bad_values_naming_field(kw, field):
    with pytest.raises(ValueError, match=field):
        odo(**kw)


def test_px4_mode_packing_and_names():
    assert px4_custom_mode(4, 3) == (4 << 16) | (3 << 24)
    assert px4_main_sub(px4_custom_mode(4, 3)) == (4, 3)
    assert mode_name("px4", px4_custom_mode(4, 3)) == "AUTO.LOITER"
    assert mode_name("px4", px4_custom_mode(6)) == "OFFBOARD"
    assert is_offboard_mode("px4", px4_custom_mode(6))
    assert not is_offboard_mode("px4", px4_custom_mode(3))
    assert mode_name("px4", px4_custom_mode(42)).startswith("UNKNOWN")


def test_ardupilot_mode_names():
    assert mode_name("ardupilot", 4) == "GUIDED" and is_offboard_mode("ardupilot", 4)
    assert mode_name("ardupilot", 17) == "BRAKE" and not is_offboard_mode("ardupilot", 5)
    assert not is_offboard_mode("other", 4)


def test_boot_clock_uses_least_delay_and_handles_reboot():
    clock = BootClock()
    assert clock.from_ms(1000, arrival_s=50.2) == pytest.approx(50.2)
    assert clock.from_ms(2000, arrival_s=51.1) == pytest.approx(51.1)   # smaller delay
    assert clock.from_ms(3000, arrival_s=52.5) == pytest.approx(52.1)   # 0.4 s late
    assert clock.from_ms(100, arrival_s=60.0) == pytest.approx(60.0)    # rebooted
    assert clock.from_us(1.7e15, arrival_s=61.0) == 61.0                # UNIX time
    assert clock.from_ms(math.nan, arrival_s=62.0) == 62.0


def test_boot_clock_follows_an_autopilot_clock_that_runs_slow():
    # PX4 SITL's clock ran 1.6 % slow: over 60 s an all-time minimum would be 1 s behind
    clock = BootClock()
    for i in range(1800):  # 30 Hz for 60 s, 20 ms transport delay
        arrival_s = 100.0 + i / 30.0
        stamped = clock.from_ms(1000.0 * (i / 30.0) / 1.016, arrival_s + 0.02)
    assert arrival_s + 0.02 - stamped < 0.1


def test_serial_url_parsing_and_url_validation():
    assert parse_serial_url("/dev/ttyAMA0,921600") == ("/dev/ttyAMA0", 921600)
    assert parse_serial_url("/dev/ttyUSB0") == ("/dev/ttyUSB0", 57600)
    assert parse_serial_url("udpin:0.0.0.0:14540") is None
    for url in ("udpin:0.0.0.0:14540", "udpout:127.0.0.1:14550", "tcp:127.0.0.1:5760"):
        assert LinkParams(url=url).url == url
    for url in ("udp:0.0.0.0", "tcp:host:99999", "COM", "", "udpin::14540"):
        with pytest.raises(ValueError, match="url must be"):
            LinkParams(url=url)


def test_link_params_ranges():
    with pytest.raises(ValueError, match=r"our_compid must be in \[1, 255\]"):
        LinkParams(our_compid=0)
    with pytest.raises(ValueError, match="reconnect_max_s"):
        LinkParams(reconnect_min_s=2.0, reconnect_max_s=1.0)


def test_fake_link_records_and_injects():
    link = FakeLink("ardupilot", clock=lambda: 5.0)
    link.send_velocity_ned(np.array([1.0, 0.0, 0.0]), 0.1)
    link.send_command_long(176, (1, 4))
    link.send_statustext("x" * 80)
    assert link.velocities()[0].fields["type_mask"] == 0x05C7
    assert link.commands()[0].fields["params"] == (1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert len(link.sent[-1].fields["text"]) == 50
    with pytest.raises(ValueError, match="finite"):
        link.send_velocity_ned((math.nan, 0, 0))
    lost = ev.LinkStatus(6.0, False, "test")
    link.inject(lost)
    assert link.poll(0.1) == [lost] and not link.connected
    assert link.poll(0.1) == []
