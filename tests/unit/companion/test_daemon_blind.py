"""A LiDAR that reports every sector unknown (UINT16_MAX) is blind, not fresh: such scans do
not refresh the scan age, so the supervisor brakes as for a dropout (FakeLink, injected time)."""

import math

import pytest

from companion.link import events as ev
from companion.perception import scan_from_obstacle_distance
from tests.unit.companion.test_daemon_scans import make_daemon

UNKNOWN = 65535


def blind(time_s):
    return scan_from_obstacle_distance(time_s, [UNKNOWN] * 72, 5, 0.0, 0.0, 20, 1000, 12)


def clear(time_s):
    # nothing within range in any sector (max_distance + 1): a known, empty view
    return scan_from_obstacle_distance(time_s, [1001] * 72, 5, 0.0, 0.0, 20, 1000, 12)


def test_all_unknown_scans_do_not_count_as_fresh():
    daemon, link, t = make_daemon()
    assert daemon.observe(t["now"]).scan_age_s == math.inf
    link.inject(clear(t["now"]))
    daemon.tick(t["now"])
    assert daemon.observe(t["now"]).scan_age_s == 0.0
    start = t["now"]
    for _ in range(20):  # 1 s of blind scans at 20 Hz
        t["now"] += 0.05
        link.inject(ev.Odometry(t["now"], (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), 0.0, "odometry"),
                    blind(t["now"]))
        daemon.tick(t["now"])
    obs = daemon.observe(t["now"])
    assert obs.scan_age_s == pytest.approx(t["now"] - start)
    assert obs.scan_age_s > daemon.supervisor.params.scan_timeout_s
    assert daemon.counters["scan_blind"] == 20
    assert daemon.rejected_counts()["scan_blind"] == 20
