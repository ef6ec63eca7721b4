"""GPS lost mid-flight on scp-sim (``--gps-loss AT:FOR``: SYS_STATUS and, on ArduPilot,
EKF_STATUS_REPORT say so as the firmware does; the odometry keeps coming) (slow).

For 4 s: the daemon brakes (``position_invalid``) instead of flying on a dead-reckoned
position (no hold request: a hold mode holds the position that is gone), starts its descent
3 s in and flies on to the goal once the GPS is back. Flown at 2.5 m: the descent lasts until
the first GPS_RAW_INT (2 Hz, as the daemon asks) after the window, 1.0-1.3 s, and the fitted
PX4 vehicle came down to 1.70-1.76 m in two runs (1.34-1.48 m before the altitude hold); the
hold takes it back above 2.3 m within 1.3 s. From sim.yaml's 1.5 m, seven local runs came
down to 0.52-0.93 m and one CI run's PX4 flight touched down as the GPS came back (exit 10,
landed). For good: it descends and lands, and
LAND disarms the vehicle on the ground."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.integration.test_e2e_flights import Flight
from tests.sitl.harness import mission

ALT_M = 2.5


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_gps_loss_brakes_holds_and_resumes(tmp_path, autopilot):
    f = Flight(tmp_path, autopilot, goal=f"18,0,{ALT_M}", sim_args=("--gps-loss", "12:4"),
               config=mission(tmp_path, supervisor={"takeoff_alt_m": ALT_M}))
    rc = f.wait(180)
    log = f.flight_log()
    rec = f.sim_record()
    states = [(r["t"], r["to_state"], r["reason"]) for r in log if r["kind"] == "state"]
    lost = [t for t, s, r in states if s == "BRAKING" and "reason=position_invalid" in r]
    assert lost, (states, f.tail())
    # out of BRAKING / DESCENDING: FLYING healthy_again, or GUARD when the drift while
    # braking took the vehicle near a trunk (PX4's fitted vehicle drifts ~0.25 m/s)
    back = [t for t, s, r in states if t > lost[0] and s not in ("BRAKING", "DESCENDING")]
    assert back, states
    # no plan is flown while the position is invalid: the brake (zero velocity), then the
    # descent straight down
    sent = [(r["source"], np.linalg.norm(r["vel_ned_m_s"][:2])) for r in log
            if r["kind"] == "setpoint" and lost[0] <= r["t"] < back[0]]
    seq = [(s, r.split()[0]) for _, s, r in states]
    traj = json.loads(f.record.read_text())["trajectory"]
    airborne = [-z for t, (_, _, z) in zip(traj["time_s"], traj["pos_ned_m"], strict=True)
                if 12.0 < t < 22.0]
    print(f"FAULT gps_loss_{autopilot}: rc {rc}, states {seq}, "
          f"braked/held {back[0] - lost[0]:.1f} s, setpoints in it {len(sent)} "
          f"{sorted({s for s, _ in sent})} max {max((v for _, v in sent), default=0.0):.2f} "
          f"m/s, collisions {rec['collisions']}, truth clearance "
          f"{rec['min_clearance_m']:.2f} m, lowest {min(airborne):.2f} m after the loss")
    assert rc == 0, f.tail()
    assert rec["collisions"] == 0
    assert not any(s == "HOLDING" for t, s, _ in states if lost[0] <= t < back[0])
    assert 3.0 < back[0] - lost[0] < 6.0
    assert {s for s, _ in sent} <= {"zero", "descend"}
    descent = [t for t, s, _ in states if s == "DESCENDING"]
    assert len(descent) == 1 and 2.9 < descent[0] - lost[0] < 3.2, states
    # the waypoint's altitude held again once the position is back (the plan's own climb took
    # 19-22 s on PX4's fitted vehicle; companion.supervisor.capture.hold_altitude)
    t_s, alt_m = np.array(traj["time_s"]), -np.array(traj["pos_ned_m"])[:, 2]
    low = int(np.argmin(np.where((t_s > 12.0) & (t_s < 22.0), alt_m, np.inf)))
    recovered = t_s[(t_s > t_s[low]) & (alt_m > ALT_M - 0.3)]
    assert len(recovered) and recovered[0] - t_s[low] < 5.0, (alt_m[low], recovered[:1])


@pytest.mark.slow
def test_gps_lost_for_good_descends_and_lands_on_ardupilot(tmp_path):
    f = Flight(tmp_path, "ardupilot", sim_args=("--gps-loss", "12:120"))
    rc = f.wait(180)
    log = f.flight_log()
    rec = f.sim_record()
    states = [(r["t"], r["to_state"], r["reason"]) for r in log if r["kind"] == "state"]
    seq = [(round(t, 1), s, r.split()[0]) for t, s, r in states]
    print(f"FAULT gps_lost_for_good_ardupilot: rc {rc}, states {seq}, collisions "
          f"{rec['collisions']}, truth clearance {rec['min_clearance_m']:.2f} m")
    assert [s for _, s, _ in seq][-4:] == ["BRAKING", "DESCENDING", "DISARMED", "EXIT"], seq
    assert "mode=LAND" in states[-1][2]  # released for LAND, which disarms on the ground
    assert rc == 4 and rec["collisions"] == 0
