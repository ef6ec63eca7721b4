"""`scp-bench peer`: the install hint without the extra, equal costs on both sides, the run."""

import json
import sys

import pytest

# scipy.stats (imported by the table module) probes sys.modules["torch"] at import: loaded
# before a test hides torch as None (a user without torch has no such entry at all)
import companion.bench.table  # noqa: F401
from companion.bench import peer
from companion.bench.speed import forest_cylinders
from companion.cli.bench import main

NO_PEER = "the peer extra is not installed (.venv/bin/pip install -e '.[peer]')"


@pytest.mark.parametrize("module", ["torch", "pytorch_mppi"])
def test_missing_extra_prints_the_install_command(module, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, module, None)  # import raises ImportError
    assert main(["peer", "--repeats", "1"]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    assert module in lines[0] and "pip install 'scp-companion[peer]'" in lines[0]


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [("--repeats", "0", "--repeats must be >= 1"), ("--samples", "0", "mppi.num_samples"),
     ("--horizon", "0", "dynamics.horizon_steps")],
)
def test_bad_arguments_exit_2(flag, value, message, capsys):
    assert main(["peer", flag, value]) == 2
    assert message in capsys.readouterr().out


def test_both_sides_compute_the_same_cost():
    pytest.importorskip("pytorch_mppi", reason=NO_PEER)
    rows = peer.cost_check(peer.peer_config(20, 30), forest_cylinders())
    assert [r["batch"] for r in rows] == ["seeded fan across the forest",
                                          "the samples of one plan() step"]
    assert all(r["float64_rel_diff"] <= peer.COST_TOLERANCE for r in rows)
    assert all(r["float32_rel_diff"] <= 1e-5 for r in rows)
    fan = rows[0]  # the discontinuous terms are part of what is compared
    assert fan["colliding_share"] > 0 and fan["over_speed_share"] > 0


def test_different_costs_stop_before_timing(monkeypatch, capsys):
    pytest.importorskip("pytorch_mppi", reason=NO_PEER)
    row = {"batch": "stub", "colliding_share": 0.0, "over_speed_share": 0.0,
           "float64_rel_diff": 1e-6, "float32_rel_diff": 1e-6}
    monkeypatch.setattr(peer, "cost_check", lambda config, cylinders: [row])
    assert main(["peer", "--repeats", "1", "--samples", "20", "--horizon", "30"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  float64 within" in out and "not timed" in out and "median of" not in out


def test_peer_prints_costs_then_times(tmp_path, capsys):
    pytest.importorskip("pytorch_mppi", reason=NO_PEER)
    path = tmp_path / "peer.json"
    argv = ["peer", "--repeats", "1", "--samples", "20", "--horizon", "30", "--json", str(path)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    result = json.loads(path.read_text())
    assert result["costs_equal"] and result["torch_threads"] == 1
    t = result["timing"]
    assert [r["side"] for r in t["rows"]] == ["ours (numpy float64)", "pytorch-mppi float32",
                                              "pytorch-mppi float64"]
    assert all(r["ms"] > 0 for r in t["rows"])
    assert t["met"] == (t["ratio"] >= peer.TARGET_RATIO)
    assert out.index("PASS  float64 within") < out.index("median of 1 steps")
    assert f"{'PASS' if t['met'] else 'MISS'}  MPPI K=20 T=30 >= 5x" in out
