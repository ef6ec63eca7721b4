"""`scp-bench speed` end to end: every row timed, the targets judged from the figures."""

import json

from companion.bench.speed import cases
from companion.cli.bench import main


def test_speed_prints_rows_and_targets(tmp_path, capsys):
    out = tmp_path / "speed.json"
    assert main(["speed", "--repeats", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert len(result["rows"]) == len(cases())
    assert all(r["scan_field_ms"] > 0 for r in result["rows"])
    assert result["geodesic_build_ms"] > 0 and result["field_build_ms"] > 0
    for t in result["targets"]:
        assert t["met"] == (t["cpu_ms"] <= t["limit_ms"])  # judged on thread CPU time
        assert f"{'PASS' if t['met'] else 'MISS'}  {t['target']}" in printed


def test_speed_rejects_bad_repeats(capsys):
    assert main(["speed", "--repeats", "0"]) == 2
    assert "--repeats must be >= 1" in capsys.readouterr().out
