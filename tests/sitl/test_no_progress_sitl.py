"""The no-progress supervision on real firmware: the daemon flies PX4 SITL and ArduCopter SITL
(via ``scp-sim proxy``) toward a goal inside a ring of trunks it cannot pass, gives up after
``supervisor.no_progress_s`` (exit 12) and releases the vehicle into the firmware's own hold.
126 s of wall time for both (2026-12-17)."""

import json

import pytest

from tests.integration.test_e2e_no_progress import RING_M, ring_world
from tests.sitl.harness import fly

HOLD_MODE = {"px4": "AUTO.LOITER", "arducopter": "LOITER"}


@pytest.mark.parametrize("kind", ["px4", "arducopter"])
def test_unreachable_goal_ends_in_no_progress_and_the_firmwares_hold(tmp_path, kind):
    f = fly(kind, str(ring_world(tmp_path)), tmp_path, timeout_s=150.0,
            guid_timeout_s=1.0 if kind == "arducopter" else None,
            supervisor={"no_progress_s": 15.0})
    (log,) = (tmp_path / "logs").glob("flight-*.jsonl")
    states = [json.loads(line) for line in log.read_text().splitlines()]
    states = [(r["to_state"], r["reason"]) for r in states if r.get("kind") == "state"]
    print(f"SITL_NO_PROGRESS {kind}: rc {f.rc}, {states[-2:]}, collisions "
          f"{f.ground_truth.get('collisions')}, truth clearance "
          f"{f.ground_truth.get('min_clearance_m')}")
    assert f.rc == 12, (states, f.tail())
    (why,) = [r for s, r in states if s == "NO_PROGRESS"]
    assert RING_M < float(why.split("goal_dist_m=")[1].split()[0]) < 4.0
    # released: the firmware itself reported its hold mode after our exit
    assert states[-1] == ("EXIT", f"reason=no_progress mode={HOLD_MODE[kind]}"), states[-1]
    assert f.ground_truth["collisions"] == 0
