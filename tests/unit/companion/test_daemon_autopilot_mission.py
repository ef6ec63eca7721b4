"""The daemon flies the autopilot's own mission (mission.source: autopilot) on FakeLink: it
waits in WAIT_DATA for the download, refuses an item it does not fly at start (exit 2,
STATUSTEXT naming it), and takes a re-upload announced by MISSION_CURRENT while flying."""

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.autopilot import make_autopilot
from companion.config.mission import ControlParams, RateParams
from companion.daemon import Daemon, DaemonParams
from companion.link import events as ev
from companion.mission.download import MissionWatch
from companion.mission.geo import unproject_deg
from companion.perception import Perception
from companion.planner import PlannerConfig, make_planner
from companion.supervisor import State, Supervisor, SupervisorParams
from tests.unit.companion.test_daemon import Rig

HOME = (47.397742, 8.545594)


def wp_item(seq: int, north_m: float, east_m: float, alt_m: float = 1.5,
            command: int = 16) -> ev.MissionItem:
    lat, lon = unproject_deg(north_m, east_m, *HOME, "aeqd")
    return ev.MissionItem(0.0, seq, 6, command, (0.0, 1.0, 0.0, math.nan), round(lat * 1e7),
                          round(lon * 1e7), alt_m)


class Autopilot:
    """Answers the daemon's mission requests from ``items``, as PX4 does."""

    def __init__(self, rig: Rig, items: list[ev.MissionItem]) -> None:
        self.rig, self.items = rig, items

    def answer(self) -> None:
        for m in self.rig.link.missions():
            if m.fields.get("answered"):
                continue
            m.fields["answered"] = True
            t = self.rig.clock.t
            if m.fields["kind"] == "request_list":
                self.rig.link.inject(ev.MissionCount(t, len(self.items)))
            elif m.fields["kind"] == "request_int":
                self.rig.link.inject(self.items[m.fields["seq"]])


def rig_with(items):
    rig = Rig()
    cfg = PlannerConfig(kind="scp").with_changes(
        mppi={"num_samples": 30}, dynamics={"horizon_steps": 60, "dt_s": 0.05})
    rig.daemon = Daemon(
        rig.link, lambda kind: make_autopilot(rig.link, kind, clock=rig.clock),
        make_planner(cfg, np.random.default_rng(3)), Perception(),
        Supervisor(SupervisorParams()), None,
        DaemonParams(rates=RateParams(gcs_hz=1.0), control=ControlParams(),
                     planner_thread=False),
        clock=rig.clock, mission_watch=MissionWatch(rig.link, None))
    rig.link.inject(ev.HomePosition(rig.clock.t, 488.0, np.zeros(3), *HOME))
    return rig, Autopilot(rig, items)


def texts(rig) -> list[str]:
    return [m.fields["text"] for m in rig.link.sent if m.kind == "statustext"]


def test_flies_the_downloaded_mission_and_takes_a_reupload():
    rig, ap = rig_with([wp_item(0, 3.0, 0.0), wp_item(1, 6.0, 0.0)])
    rig.link.inject(ev.MissionCurrent(rig.clock.t, 0, 2, 1))
    states = []
    reuploaded = False
    for _ in range(int(120 / 0.05)):
        ap.answer()
        d = rig.step()
        states.append(d.state)
        m = rig.daemon.mission
        if not reuploaded and d.state is State.FLYING and m is not None and m.index == 1:
            ap.items = [wp_item(0, 6.0, 3.0), wp_item(1, 3.0, 3.0), wp_item(2, 0.0, 3.0)]
            rig.link.inject(ev.MissionCurrent(rig.clock.t, 0, 3, 2))
            reuploaded = True
        if d.done:
            break
    assert states[0] is State.WAIT_DATA or State.WAIT_DATA in states
    assert reuploaded and d.exit_reason == "reached", (texts(rig), rig.pos)
    assert rig.daemon.mission.total == 3
    # lat/lon travel in 1e-7 degrees: about a centimetre
    assert np.allclose(rig.daemon.mission.goal_ned_m, [0.0, 3.0, -1.5], atol=0.02)
    t = texts(rig)
    assert "scp: mission from autopilot: 2 wp" in t and "scp: new mission from autopilot: 3 wp" in t
    assert any(x.startswith("scp: ARRIVED wp 3/3") for x in t), t


def test_an_item_it_does_not_fly_is_refused_at_start():
    speed = ev.MissionItem(0.0, 1, 2, mavlink.MAV_CMD_DO_CHANGE_SPEED, (1, 2, -1, 0), 0, 0, 0.0)
    rig, ap = rig_with([wp_item(0, 3.0, 0.0), speed, wp_item(2, 6.0, 0.0)])
    for _ in range(200):
        ap.answer()
        d = rig.step()
        if d.done:
            break
    assert d.state is State.FAILED and d.exit_reason == "mission_rejected"
    assert "scp: mission refused: item 1 DO_CHANGE_SPEED" in texts(rig)
    assert not rig.link.velocities() or all(
        v.fields["vel_ned_m_s"] == (0.0, 0.0, 0.0) for v in rig.link.velocities())


def test_no_answer_fails_safe_with_a_clear_reason():
    rig, _ = rig_with([])
    for _ in range(400):
        d = rig.step()
        if d.done:
            break
    assert d.state is State.FAILED and d.exit_reason == "mission_rejected"
    assert any(t.startswith("scp: mission download failed: no MISSION_COU")
               for t in texts(rig)), texts(rig)


def test_an_empty_mission_is_waited_for_until_the_pilot_uploads():
    rig, ap = rig_with([])
    rig.link.inject(ev.MissionCurrent(rig.clock.t, 0, 65535, 0))  # PX4: empty
    for i in range(400):
        ap.answer()
        d = rig.step()
        if i == 100:
            assert d.state is State.WAIT_DATA and rig.daemon.mission is None
            ap.items = [wp_item(0, 3.0, 0.0)]
            rig.link.inject(ev.MissionCurrent(rig.clock.t, 0, 1, 7))  # the upload
        if rig.daemon.mission is not None:
            break
    assert rig.daemon.mission is not None and rig.daemon.mission.total == 1
    assert "scp: mission from autopilot: 1 wp" in texts(rig)
    assert not any("refused" in t or "FAILED" in t for t in texts(rig)), texts(rig)
