"""The daemon flies real firmware through the preset forests (``make test-sitl``), and the
same flights on the stand-in as the reference beside them.

Judged by the ground truth (the proxy's: where the SITL says its simulated vehicle is,
HIL_STATE_QUATERNION / SIM_STATE, against the trunks; scp-sim's own record on the
stand-in): reached, no collision, at least ``MIN_CLEARANCE_M`` between the vehicle's body
and any trunk (ArduCopter 0.2 m; PX4 0 m, no contact; on the firmware and its stand-in
alike), and the daemon's own clearance figure within 0.1 m of the truth.
"""


import pytest

from tests.sitl.harness import MIN_CLEARANCE_M, TRUTH_SOURCE, fly, fly_standin, report_flight

CLEARANCE_AGREEMENT_M = 0.1


@pytest.mark.parametrize("target", ["sitl", "scp-sim"])
@pytest.mark.parametrize("kind, world, guid_timeout_s", [
    ("px4", "forest_a", None),
    ("px4", "forest_c", None),
    ("arducopter", "forest_a", None),     # GUID_TIMEOUT at the firmware default, 3 s
    ("arducopter", "forest_c", None),
    ("arducopter", "forest_a", 1.0),      # as docs/install-companion.md advises
])
def test_daemon_flies_through_forest(tmp_path, target, kind, world, guid_timeout_s):
    f = (fly if target == "sitl" else fly_standin)(kind, world, tmp_path, guid_timeout_s)
    row = f.row() | {"guid_timeout_s": guid_timeout_s or (3.0 if kind == "arducopter" else None)}
    report_flight(row)
    assert f.rc == 0 and f.summary.get("reached"), (row, f.tail())
    # the daemon read the link-loss timeout from the firmware (PARAM_REQUEST_READ)
    expected = ("COM_OF_LOSS_T", 1.0) if kind == "px4" else ("GUID_TIMEOUT", row["guid_timeout_s"])
    assert f.link_loss_param() == expected, f.tail()
    truth = f.ground_truth
    if target == "sitl":  # the proxy placed the vehicle by the firmware's simulated state
        assert truth["position_source"] == TRUTH_SOURCE[kind], row
    assert truth["collisions"] == 0, row
    assert truth["min_clearance_m"] >= MIN_CLEARANCE_M[kind], row
    gap_m = abs(f.summary["min_clearance_m"] - truth["min_clearance_m"])
    assert gap_m <= CLEARANCE_AGREEMENT_M, row
