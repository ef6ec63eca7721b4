"""Smoke run of `scp-bench table` (what CI runs): one world, two trials, two methods."""

import argparse
import csv
import json
import math

import pytest

from companion.bench import table


def _args(tmp_path, **kw):
    parser = argparse.ArgumentParser()
    table.add_arguments(parser)
    argv = ["--worlds", "forest_a", "--methods", "scp_mppi_k50", "mppi_k50", "--trials", "2",
            "--jobs", "1", "--seed", "7", "--out", str(tmp_path)]
    return parser.parse_args(argv + kw.get("extra", []))


@pytest.mark.slow
def test_smoke_table_writes_every_output(tmp_path, capsys):
    assert table.main(_args(tmp_path)) == 0
    rows = list(csv.DictReader((tmp_path / "results.csv").read_text().splitlines()))
    assert len(rows) == 4
    assert {r["method"] for r in rows} == {"scp_mppi_k50", "mppi_k50"}
    assert {r["trial"] for r in rows} == {"0", "1"}
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["flights"]) == 4 and len(doc["summary"]) == 2
    assert doc["settings"]["seed"] == 7
    md = (tmp_path / "table.md").read_text()
    assert "### forest_a" in md and "SCP-MPPI (K = 50)" in md and "MPPI (K = 50)" in md
    png = (tmp_path / "forest_a.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    err = capsys.readouterr().err
    assert "4/4" in err


def test_bad_arguments_give_a_clear_error_not_a_traceback(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    table.add_arguments(parser)
    assert table.main(parser.parse_args(["--methods", "nope", "--out", str(tmp_path)])) == 2
    assert "unknown method 'nope'" in capsys.readouterr().err
    assert table.main(parser.parse_args(["--worlds", "no_such_world", "--out",
                                         str(tmp_path)])) == 2
    assert "no_such_world" in capsys.readouterr().err
    assert table.main(parser.parse_args(["--trials", "0", "--out", str(tmp_path)])) == 2
    bad = tmp_path / "methods.yaml"
    bad.write_text("x: {label: X, planner: {kind: bogus}}\n")
    assert table.main(parser.parse_args(["--methods-file", str(bad)])) == 2
    assert "bogus" in capsys.readouterr().err


def _flight(world, method, trial, success, failure="", ft=10.0, clearance=0.5):
    import numpy as np

    from companion.bench.episode import EpisodeResult

    return EpisodeResult(world, method, trial, 0, success, failure, ft, 2.0 * ft, 2.0,
                         clearance, 1.0, 3.0, 4.0, 1, 10, 0, 0.1, np.zeros((2, 2))).row()


def test_summary_counts_failures_and_averages_successes_only():
    rows = [_flight("w", "m", 0, True, ft=10.0), _flight("w", "m", 1, True, ft=20.0),
            _flight("w", "m", 2, False, "stuck", 5.0),
            _flight("w", "m", 3, False, "collision", 1.0)]
    (s,) = table.summarize(rows, ["w"], ["m"])
    assert s["success_rate_pct"] == 50.0
    assert s["success_rate_pct_ci"] == pytest.approx([15.0, 85.0], abs=0.1)  # Wilson 2 of 4
    assert s["flight_time_s"] == 15.0
    half = 12.706204736174698 * math.sqrt(50.0) / math.sqrt(2.0)  # t(0.975, 1) * s / sqrt(n)
    assert s["flight_time_s_ci"] == pytest.approx([15.0 - half, 15.0 + half])
    assert s["min_clearance_m_ci"] == [0.5, 0.5]  # over all four flights, no spread
    assert (s["collisions"], s["stucks"], s["timeouts"]) == (1, 1, 0)
    assert s["deadline_miss_pct"] == pytest.approx(10.0)
    assert "vs_reference" not in s  # the reference itself


def test_summary_pairs_flights_against_the_reference_and_pools_worlds(tmp_path):
    from companion.bench.episode import Method

    rows = []
    for w in ("a", "b"):
        for t in range(5):
            rows.append(_flight(w, "ref", t, True))
            rows.append(_flight(w, "other", t, t == 0, "" if t == 0 else "collision"))
    summary = table.summarize(rows, ["a", "b"], ["ref", "other"])
    by = {(s["world"], s["method"]): s for s in summary}
    assert set(by) == {(w, m) for w in ("a", "b", "all") for m in ("ref", "other")}
    pooled = by[("all", "other")]
    assert (pooled["flights"], pooled["successes"]) == (10, 2)
    assert pooled["vs_reference"] == {"reference": "ref", "pairs": 10, "only_reference": 8,
                                      "only_method": 0, "p_value": pytest.approx(2 * 0.5**8)}
    assert by[("a", "other")]["vs_reference"]["p_value"] == pytest.approx(2 * 0.5**4)
    methods = {"ref": Method("ref", "Ref", {}), "other": Method("other", "Other", {})}
    md = table.format_table(summary, methods, ["a", "b"])
    assert "### all worlds" in md
    assert "| Other | 20 [6, 51] | 8/0, p = 0.0078 |" in md
    assert "| Ref | 100 [72, 100] | ref |" in md
    table.write_summary_csv(tmp_path / "summary.csv", summary)
    out = list(csv.DictReader((tmp_path / "summary.csv").read_text().splitlines()))
    row = next(r for r in out if r["world"] == "all" and r["method"] == "other")
    assert float(row["success_rate_pct_lo"]) == pytest.approx(5.67, abs=0.01)
    assert float(row["vs_reference_p_value"]) == pytest.approx(0.0078125)


def test_methods_limits_key_sets_the_clamp_and_is_checked(tmp_path, capsys):
    from companion.supervisor.limits import LimitParams

    # The shipped rows set no limits: the supervisor's defaults (the 2 m/s clamp), as before.
    shipped = table.load_methods(table.DEFAULT_METHODS_FILE)
    assert all(m.limit_params() == LimitParams() for m in shipped.values())
    good = tmp_path / "methods.yaml"
    good.write_text("fast:\n  label: F\n  planner: {cost: {speed_max_m_s: 3.0}}\n"
                    "  limits: {speed_max_m_s: 3.2}\n")
    assert table.load_methods(good)["fast"].limit_params().speed_max_m_s == 3.2
    parser = argparse.ArgumentParser()
    table.add_arguments(parser)
    for limits, words in (("{speed_max_m_s: 0}", ("limits.speed_max_m_s", "(0, 20]")),
                          ("{speed_max: 3}", ("limits.speed_max", "speed_max_m_s")),
                          ("[3]", ("limits", "mapping"))):
        bad = tmp_path / "bad.yaml"
        bad.write_text(f"x:\n  label: X\n  planner: {{}}\n  limits: {limits}\n")
        assert table.main(parser.parse_args(["--methods-file", str(bad)])) == 2
        err = capsys.readouterr().err
        assert "bad.yaml: x: " in err and all(w in err for w in words), err
