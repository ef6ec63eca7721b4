"""GPS lost for 4 s mid-flight on scp-sim (``--gps-loss 12:4``: SYS_STATUS and, on ArduPilot,
EKF_STATUS_REPORT say so as the firmware does; the odometry keeps coming): the daemon brakes
(``position_invalid``) instead of flying on a dead-reckoned position, keeps braking (no hold
request: a hold mode holds the position that is gone) and flies on to the goal once the GPS
is back (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.integration.test_e2e_flights import Flight


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_gps_loss_brakes_holds_and_resumes(tmp_path, autopilot):
    f = Flight(tmp_path, autopilot, sim_args=("--gps-loss", "12:4"))
    rc = f.wait(180)
    log = f.flight_log()
    rec = f.sim_record()
    states = [(r["t"], r["to_state"], r["reason"]) for r in log if r["kind"] == "state"]
    lost = [t for t, s, r in states if s == "BRAKING" and "reason=position_invalid" in r]
    assert lost, (states, f.tail())
    # out of BRAKING: FLYING healthy_again, or GUARD when the drift while braking took the
    # vehicle near a trunk (PX4's fitted vehicle drifts ~0.25 m/s)
    back = [t for t, s, r in states if t > lost[0] and s != "BRAKING"]
    assert back, states
    # no plan is flown while the position is invalid: only the brake (zero velocity)
    sent = [(r["source"], np.linalg.norm(r["vel_ned_m_s"][:2])) for r in log
            if r["kind"] == "setpoint" and lost[0] <= r["t"] < back[0]]
    seq = [(s, r.split()[0]) for _, s, r in states]
    print(f"FAULT gps_loss_{autopilot}: rc {rc}, states {seq}, "
          f"braked/held {back[0] - lost[0]:.1f} s, setpoints in it {len(sent)} "
          f"{sorted({s for s, _ in sent})} max {max((v for _, v in sent), default=0.0):.2f} "
          f"m/s, collisions {rec['collisions']}, truth clearance "
          f"{rec['min_clearance_m']:.2f} m")
    assert rc == 0, f.tail()
    assert rec["collisions"] == 0
    assert not any(s == "HOLDING" for t, s, _ in states if lost[0] <= t < back[0])
    assert 3.0 < back[0] - lost[0] < 6.0
    assert {s for s, _ in sent} <= {"zero"}
