"""Issue 13 part 2's "must show" on real firmware (tests.sitl.signing_flight): ArduCopter SITL
keyed with SETUP_SIGNING signs everything and ignores unsigned, wrongly signed and replayed
commands on its telemetry links; the daemon (require_signed) flies forest_a through
``scp-sim proxy --signing-key`` while a stranger with a wrong key sends LAND to the firmware
and forged HEARTBEATs and scans towards the daemon, and both ignore it (about 80 s of wall
time, most of it the EKF start). PX4 SITL here predates MAV_SIGN_CFG: it neither signs nor
checks (about 15 s)."""

import json

from tests.sitl.harness import MIN_CLEARANCE_M, report_flight
from tests.sitl.signing_flight import fly_signed_arducopter, probe_px4


def test_signed_flight_on_arducopter_and_a_stranger_is_ignored(tmp_path):
    r = fly_signed_arducopter(tmp_path)
    f, facts = r.flight, r.facts
    row = f.row() | {"guid_timeout_s": 1.0}
    print("SITL_SIGNING " + json.dumps(facts))
    report_flight(row, {"rejected": f.summary.get("rejected")})
    # the firmware once keyed: signs on every link with the channel as link id (Copter
    # streams little unasked: a few frames a second on these links; on SERIAL1 the daemon
    # refused none of thousands) ...
    assert facts["before_key_serial2"]["signed"] == 0 and facts["before_key_unsigned_acked"]
    for serial in (0, 2):
        share = facts[f"after_key_serial{serial}"]
        assert share["frames"] >= 2 and share["signed"] == share["frames"], facts
        assert set(share["link_ids"]) == {serial}, facts
    # ... ignores unsigned, wrong-key and replayed commands except on channel 0
    assert not facts["unsigned_acked"] and facts["unsigned_acked_serial0"], facts
    assert not facts["wrong_key_acked"] and not facts["replay_acked"], facts
    assert facts["right_key_learned_acked"], facts
    assert "ERROR: Won't setup signing when armed" in facts["setup_signing_armed_texts"], facts
    # the signed flight: reached, no collision, the stranger's frames into the proxy dropped
    # there (not the firmware's address), nothing of ours dropped by the proxy, none of the
    # firmware's frames refused by the daemon
    assert f.rc == 0 and f.summary.get("reached"), (row, f.tail())
    assert f.ground_truth["collisions"] == 0, row
    assert f.ground_truth["min_clearance_m"] >= MIN_CLEARANCE_M["arducopter"], row
    rejected = f.summary["rejected"]
    assert not {k for k in rejected if k.startswith("rejected_signing_")}, rejected
    assert facts["proxy_rejected"] == ["{}"], facts
    assert facts["proxy_rejected_address"][0] > 100, facts
    assert facts["stranger_sent"]["land_to_firmware"] > 100, facts


def test_px4_sitl_neither_signs_nor_checks(tmp_path):
    facts = probe_px4(tmp_path)
    print("SITL_SIGNING_PX4 " + json.dumps(facts))
    assert facts["before_key"]["signed"] == 0 and facts["after_key"]["signed"] == 0, facts
    assert facts["unsigned_acked"] and facts["wrong_key_acked"] and facts["right_key_acked"]
    # what works: the daemon signs (PX4 does not check) and takes PX4's unsigned frames;
    # require_signed would drop every one of them
    lax, strict = (facts[f"daemon_link_require_signed_{v}"] for v in ("false", "true"))
    assert lax["connected"] and lax["odometry"] > 10 and lax["acks"] >= 1, lax
    assert not strict["connected"] and strict["counters"]["rejected_signing_unsigned"] > 100
