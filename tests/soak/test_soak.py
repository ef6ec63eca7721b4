"""A short soak (one minute of the patrol with every fault) as a slow end-to-end test."""

import json

import pytest

from tests.soak import run_soak


@pytest.mark.slow
def test_a_minute_of_patrol_with_faults(tmp_path):
    summary = run_soak.run(1.0, tmp_path)
    run_soak.plot(tmp_path)
    tail = (tmp_path / "daemon.log").read_text()[-2000:]
    assert summary["exit_code"] in run_soak.CLEAN_EXITS, tail
    assert summary["seconds_sampled"] >= 50
    assert summary["planner_hz_median"] >= 8
    assert summary["setpoint_gap_max_ms"] < 250.0  # the 100 ms limit is for make soak's quiet run
    assert (tmp_path / "soak.png").read_bytes()[:4] == b"\x89PNG"
    series = json.loads((tmp_path / "soak.json").read_text())["series"]
    assert max(s["rss_mb"] for s in series) < 1000.0
