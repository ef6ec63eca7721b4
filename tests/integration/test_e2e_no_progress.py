"""A goal the planner cannot reach (inside a ring of trunks with 0.3 m gaps, narrower than the
0.6 m body), flown by the daemon on scp-sim (slow): instead of hovering at the ring until
the battery runs out, it gives up after ``supervisor.no_progress_s``, exit 12, released into
the autopilot's hold."""

from __future__ import annotations

import json
import math

import pytest
import yaml

from tests.integration.test_e2e_flights import Flight
from tests.sitl.harness import mission

GOAL_NE_M = (10.0, 0.0)
RING_M, TRUNKS, TRUNK_R_M = 1.5, 7, 0.5  # centre spacing 1.30 m: gaps of 0.30 m


def ring_world(tmp_path):
    """A world file: the goal inside a ring of TRUNKS trunks, start 10 m south of it."""
    trunks = [[GOAL_NE_M[0] + RING_M * math.cos(2 * math.pi * k / TRUNKS),
               GOAL_NE_M[1] + RING_M * math.sin(2 * math.pi * k / TRUNKS), TRUNK_R_M]
              for k in range(TRUNKS)]
    path = tmp_path / "ring.yaml"
    path.write_text(yaml.safe_dump({"name": "ring", "cylinders": trunks,
                                    "start": [0.0, 0.0, 1.5], "goal": [*GOAL_NE_M, 1.5]}))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_unreachable_goal_ends_in_no_progress_and_hold(tmp_path, autopilot):
    f = Flight(tmp_path, autopilot, world=str(ring_world(tmp_path)),
               goal=f"{GOAL_NE_M[0]},{GOAL_NE_M[1]},1.5",
               config=mission(tmp_path, supervisor={"no_progress_s": 15.0}))
    rc = f.wait(120)
    states = [(r["t"], r["to_state"], r["reason"]) for r in f.flight_log() if r["kind"] == "state"]
    rec = f.sim_record()
    events = json.loads(f.record.read_text())["events"]
    summary = f.daemon_summary()
    print(f"NO_PROGRESS {autopilot}: rc {rc}, {states[-2:]}, collisions {rec['collisions']}, "
          f"truth clearance {rec['min_clearance_m']:.2f} m, flight {summary['flight_time_s']} s")
    assert rc == 12, f.tail()
    assert summary["reason"] == "no_progress" and not summary["reached"]
    (_, _, why), = [s for s in states if s[1] == "NO_PROGRESS"]
    dist = float(why.split("goal_dist_m=")[1].split()[0])
    assert RING_M < dist < 4.0  # hovering outside the ring, closest to the goal
    assert float(why.split("for_s=")[1].split()[0]) >= 15.0
    assert states[-1][1] == "EXIT" and "no_progress" in states[-1][2]
    hold = "AUTO.LOITER" if autopilot == "px4" else "LOITER"
    assert any(e["kind"] == "mode" and e["text"].split(":")[0].endswith(hold) for e in events)
    assert rec["collisions"] == 0
