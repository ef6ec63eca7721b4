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


def test_set_specs_and_the_grid():
    assert sweep.parse_set("planner.mppi.num_samples=50,100") == (
        "planner.mppi.num_samples", [50, 100])
    assert sweep.parse_set("perception.decay_s=0.5,1")[1] == [0.5, 1]
    for bad in ("mppi.num_samples=50", "planner.mppi.num_samples", "planner.=1",
                "planner.svgd.iterations=1,1"):
        with pytest.raises(ValueError, match="--set"):
            sweep.parse_set(bad)
    points = sweep.grid([("planner.mppi.num_samples", [50, 100]),
                         ("planner.svgd.iterations", [1, 3])])
    assert points == [{"planner.mppi.num_samples": k, "planner.svgd.iterations": L}
                      for k in (50, 100) for L in (1, 3)]
    with pytest.raises(ValueError, match="twice"):
        sweep.grid([("planner.a.b", [1]), ("planner.a.b", [2])])


def test_grid_methods_set_each_point_on_the_base_and_check_it():
    from companion.bench.episode import Method

    base = Method("scp", "SCP", {"kind": "scp_svgd", "mppi": {"num_samples": 50}})
    points = sweep.grid([("planner.mppi.num_samples", [20, 80]),
                         ("planner.svgd.iterations", [0, 2])])
    methods = sweep.grid_methods(base, points)
    m = methods["scp[mppi.num_samples=80,svgd.iterations=2]"]
    assert m.config().mppi.num_samples == 80 and m.config().svgd.iterations == 2
    assert m.config().kind == "scp_svgd"
    assert base.planner == {"kind": "scp_svgd", "mppi": {"num_samples": 50}}  # not mutated
    with pytest.raises(ValueError, match=r"mppi.num_samples=0"):
        sweep.grid_methods(base, [{"planner.mppi.num_samples": 0}])


def test_scp_bench_sweep_flies_the_grid_and_writes_one_row_per_setting(tmp_path, monkeypatch):
    import argparse
    import csv

    import numpy as np

    from companion.bench import table
    from companion.bench.episode import EpisodeResult

    def fake(job):  # success falls with K, speed rises with L: the figure has something
        cfg = job.method.config()
        ok = job.trial < 4 - cfg.mppi.num_samples // 50
        speed = 1.0 + 0.1 * cfg.svgd.iterations + 0.01 * job.trial
        return EpisodeResult(job.world.name, job.method.name, job.trial, job.seed, ok,
                             "" if ok else "stuck", 20.0, 20.0 * speed, speed, 0.3, 10.0, 5.0,
                             6.0, 0, 100, 0, 0.1, np.zeros((2, 2)))

    monkeypatch.setattr(table, "run_job", fake)
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    args = parser.parse_args([
        "--set", "planner.mppi.num_samples=50,100", "--set", "planner.svgd.iterations=1,3",
        "--worlds", "forest_a", "--random-worlds", "1", "--trials", "4",
        "--out", str(tmp_path)])
    assert sweep.run(args) == 0
    assert len(list(csv.DictReader((tmp_path / "results.csv").open()))) == 4 * 2 * 4
    md = (tmp_path / "sweep.md").read_text()
    assert "| mppi.num_samples | svgd.iterations | flights | SR [%] |" in md
    assert "| 50 | 1 | 8 | 75 [41, 93] | ref |" in md
    assert "| 100 | 3 | 8 | 50 [22, 78] | 2/0, p = 0.5 |" in md
    doc = json.loads((tmp_path / "results.json").read_text())
    assert [s["setting"]["planner.svgd.iterations"] for s in doc["summary"]] == [1, 3, 1, 3]
    assert doc["settings"]["grid"] == {"planner.mppi.num_samples": [50, 100],
                                       "planner.svgd.iterations": [1, 3]}
    assert (tmp_path / "grid.png").read_bytes()[:4] == b"\x89PNG"
    bad = parser.parse_args(["--set", "planner.mppi.num_samples=0", "--out", str(tmp_path)])
    assert sweep.run(bad) == 2
