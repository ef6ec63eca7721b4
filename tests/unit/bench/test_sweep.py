"""The speed-sweep summary and figure (companion.bench.sweep) on hand-made flights."""

import json

import pytest

from companion.bench import sweep


def _flight(world, method, success, failure="", speed=1.0, clearance=0.3):
    return {"world": world, "method": method, "success": success, "failure": failure,
            "avg_speed_m_s": speed, "flight_time_s": 20.0, "rms_jerk_m_s3": 10.0,
            "min_clearance_m": clearance}


def test_summary_per_group_and_speed():
    flights = [_flight("a", "slow", True, speed=1.0, clearance=0.4),
               _flight("b", "slow", True, speed=1.2, clearance=0.3),
               _flight("a", "fast", True, speed=2.0, clearance=0.2),
               _flight("b", "fast", False, "collision", speed=9.0, clearance=-0.1)]
    rows = sweep.summarize(flights, {"fast": 3.0, "slow": 1.5}, {"g1": ["a"], "g2": ["b"]})
    by = {(r["group"], r["speed_max_m_s"]): r for r in rows}
    assert [r["speed_max_m_s"] for r in rows if r["group"] == "all"] == [1.5, 3.0]
    fast = by[("all", 3.0)]
    assert (fast["successes"], fast["flights"], fast["collisions"]) == (1, 2, 1)
    assert fast["avg_speed_m_s"] == 2.0  # over successes only
    assert fast["clearance_worst_m"] == -0.1 and fast["clearance_mean_m"] == pytest.approx(0.05)
    assert fast["worst_world_successes"] == 0
    assert by[("g1", 1.5)]["success_pct"] == 100.0
    assert "| all | 3.0 | 1/2 | 0 | 1/0/0 |" in sweep.format_markdown(rows)


def test_main_reads_a_table_run_and_draws(tmp_path):
    doc = {"settings": {"methods": {
        "v2": {"planner": {"cost": {"speed_max_m_s": 2.0}}, "perception": {}, "limits": {}},
        "v15": {"planner": {}, "perception": {}, "limits": {}}}},
        "flights": [_flight("w", "v2", True, 1.8), _flight("w", "v15", True, 1.1)]}
    (tmp_path / "results.json").write_text(json.dumps(doc))
    assert sweep.main([str(tmp_path / "results.json"), "--group", "g=w",
                       "--out", str(tmp_path / "o")]) == 0
    rows = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert [(r["group"], r["speed_max_m_s"]) for r in rows] == [
        ("g", 1.5), ("g", 2.0), ("all", 1.5), ("all", 2.0)]
    assert (tmp_path / "o" / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert sweep.main([str(tmp_path / "results.json"), "--group", "bad",
                       "--out", str(tmp_path / "o")]) == 2
