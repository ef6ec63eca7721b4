"""A LiDAR outage in flight on real firmware (``make test-sitl``; skipped with the reason
when ../shared/sitl is absent).

``scp-sim proxy --scan-outage`` sends no scans for OUTAGE_S from OUTAGE_AT_S after the
daemon's first setpoint (about 4 s into forest_a). The daemon must brake (stale_scan), ask
the firmware for its hold (PX4 AUTO.LOITER, ArduCopter BRAKE then LOITER) while the scans stay
away, and once they are back take the vehicle again at once: the zero velocity it streamed
through the brake and the hold is the pre-stream PX4 wants before OFFBOARD, so a second one
would only leave the vehicle in a hold that drifts with PX4's estimate. Then on to the goal.
Judged by the daemon's flight log and the proxy's ground truth: from the outage's start to
AFTER_S past its end the vehicle keeps MIN_CLEARANCE_M (ArduCopter 0.2 m, PX4 no contact).
"""


import numpy as np
import pytest

from tests.sitl.harness import MIN_CLEARANCE_M, flight_states, fly, report_flight

OUTAGE_AT_S, OUTAGE_S = 6.0, 3.5  # stale 0.6 s in, the hold 2 s later, 0.9 s in the hold
REENGAGE_WITHIN_S = 0.2  # HOLDING -> PRESTREAM -> ENGAGING: a tick or two, no pre-stream
ENGAGED_WITHIN_S = 2.0  # the firmware's mode change, as at the first engage
AFTER_S = 5.0


@pytest.mark.parametrize("kind", ["px4", "arducopter"])
def test_scan_outage_brakes_holds_and_reengages_at_once(tmp_path, kind):
    f = fly(kind, "forest_a", tmp_path,
            proxy_args=("--scan-outage", f"{OUTAGE_AT_S:g}:{OUTAGE_S:g}"))
    row = f.row() | {"world": "forest_a scan outage",
                     "guid_timeout_s": 3.0 if kind == "arducopter" else None}
    report_flight(row)
    assert f.rc == 0 and f.summary.get("reached"), (row, f.tail())
    outage = [(e["text"], e["time_s"]) for e in f.record["events"] if e["kind"] == "scan_outage"]
    assert [text for text, _ in outage] == ["start", "end"], f.record["events"]
    rows = flight_states(tmp_path / "logs")
    changes = [(r["from_state"], r["to_state"]) for r in rows]
    i = changes.index(("FLYING", "BRAKING"))
    assert "stale_scan" in rows[i]["reason"], rows[i]
    want = [("BRAKING", "HOLDING"), ("HOLDING", "PRESTREAM"), ("PRESTREAM", "ENGAGING"),
            ("ENGAGING", "FLYING")]
    assert changes[i + 1:i + 5] == want, changes
    assert "mode=hold" in rows[i + 2]["reason"], rows[i + 2]  # the firmware held
    prestream, engaging, flying = (rows[i + k]["t"] for k in range(2, 5))
    assert engaging - prestream <= REENGAGE_WITHIN_S, rows[i:i + 5]
    assert flying - engaging <= ENGAGED_WITHIN_S, rows[i:i + 5]
    # the truth from the outage to AFTER_S past its end: what the brake, the hold and the
    # re-engage did (the rest of the flight is test_flights' to judge, by the same floor)
    track = f.record["trajectory"]
    t, clear = np.array(track["time_s"]), np.array(track["clearance_m"])
    during = (t >= outage[0][1]) & (t <= outage[1][1] + AFTER_S)
    assert during.any() and clear[during].min() >= MIN_CLEARANCE_M[kind], (
        f"{clear[during].min():.3f} m", row)
