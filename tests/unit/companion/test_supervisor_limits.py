"""Speed/altitude clamps, back-away velocity and the sd_notify watchdog."""

import os
import socket

import numpy as np

from companion.supervisor import LimitParams, SystemdNotifier, backaway_velocity, clamp_velocity

LIM = LimitParams(speed_max_m_s=2.0, vertical_speed_max_m_s=0.5, alt_min_m=1.0, alt_max_m=4.0)


def test_clamp_horizontal_speed_keeps_direction():
    v = clamp_velocity(np.array([3.0, 4.0, 0.0]), np.array([0, 0, -2.0]), LIM)
    np.testing.assert_allclose(v, [1.2, 1.6, 0.0])


def test_clamp_vertical_and_altitude_band():
    mid = np.array([0, 0, -2.0])
    assert clamp_velocity(np.array([0, 0, -3.0]), mid, LIM)[2] == -0.5
    high = np.array([0, 0, -4.2])
    assert clamp_velocity(np.array([0, 0, -1.0]), high, LIM)[2] > 0
    low = np.array([0, 0, -0.8])
    assert clamp_velocity(np.array([0, 0, 1.0]), low, LIM)[2] < 0


def test_clamp_non_finite_gives_zero():
    assert np.all(clamp_velocity(np.array([np.nan, 0, 0]), np.zeros(3), LIM) == 0)


def test_backaway_points_away_from_hit():
    v = backaway_velocity(np.array([0, 0, -2.0]), np.array([0.0, 0.3]), LIM)
    np.testing.assert_allclose(v, [0.0, -LIM.guard_speed_m_s, 0.0])
    assert np.all(backaway_velocity(np.zeros(3), None, LIM) == 0)


def test_notifier_sends_datagrams_to_a_real_socket(tmp_path):
    path = str(tmp_path / "notify.sock")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.settimeout(1.0)
    try:
        n = SystemdNotifier(path, min_interval_s=1.0)
        assert n.enabled
        n.ready("starting")
        n.watchdog(10.0)
        n.watchdog(10.5)  # throttled
        n.watchdog(11.0)
        n.status("FLYING")
        n.stopping()
        got = [server.recv(256).decode() for _ in range(5)]
        n.close()
    finally:
        server.close()
    assert got == ["READY=1\nSTATUS=starting", "WATCHDOG=1", "WATCHDOG=1", "STATUS=FLYING",
                   "STOPPING=1"]


def test_notifier_is_noop_without_env(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = SystemdNotifier()
    assert not n.enabled and not n.notify("READY=1")
    assert "NOTIFY_SOCKET" not in os.environ


def test_notifier_survives_missing_socket(tmp_path):
    n = SystemdNotifier(str(tmp_path / "absent.sock"))
    assert n.enabled and not n.notify("WATCHDOG=1")
