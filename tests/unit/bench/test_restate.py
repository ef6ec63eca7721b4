"""Re-stating a finished run's results.json with intervals (companion.bench.restate)."""

import json

from companion.bench import restate


def _flight(world, method, trial, success):
    return {"world": world, "method": method, "trial": trial, "seed": 0, "success": success,
            "failure": "" if success else "stuck", "flight_time_s": 20.0 + trial,
            "path_length_m": 20.0, "avg_speed_m_s": 1.0, "min_clearance_m": 0.3,
            "rms_jerk_m_s3": None if not success else 10.0, "planner_ms_median": 5.0,
            "deadline_misses": 0, "planner_steps": 200}


def test_restate_a_results_json(tmp_path, capsys):
    flights = [_flight(w, m, t, m == "scp_mppi_k50" or t == 0)
               for w in ("forest_a", "forest_b") for m in ("scp_mppi_k50", "mppi_k50")
               for t in range(10)]
    doc = {"settings": {"worlds": ["forest_a", "forest_b"],
                        "methods": {"scp_mppi_k50": {}, "mppi_k50": {}}}, "flights": flights}
    (tmp_path / "results.json").write_text(json.dumps(doc))
    assert restate.main([str(tmp_path / "results.json"), "--out", str(tmp_path / "t.md")]) == 0
    md = (tmp_path / "t.md").read_text()
    assert "### all worlds" in md
    assert "| MPPI (K = 50) | 10 [3, 30] | 18/0, p < 0.001 |" in md  # labels from methods.yaml
    assert "| SCP-MPPI (K = 50) | 100 [84, 100] | ref |" in md
    assert restate.main([str(tmp_path / "results.json"), "--reference", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
