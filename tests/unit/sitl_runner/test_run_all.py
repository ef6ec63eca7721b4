"""make test-sitl: a failed part runs once more, and the summary lines of what failed come at
the end, where CI's excerpt of the output is."""

import io
import json

from tests.sitl import run_all


class _Proc:
    def __init__(self, text: str) -> None:
        self.stdout = io.StringIO(text)


def test_pump_collects_failed_and_errored_tests(capsys) -> None:
    failures: list[str] = []
    run_all._pump("px4", _Proc(
        "....F.\n"
        "ERROR    asyncio:base_events.py:1 Task exception was never retrieved\n"
        "=========================== short test summary info ============================\n"
        "FAILED tests/conformance/test_conformance.py::test_a[px4-firmware] - AssertionError: x\n"
        "ERROR tests/conformance/test_conformance.py::test_b[px4-firmware] - TimeoutError\n"
        "1 failed, 4 passed\n"), failures)
    assert failures == [
        "FAILED tests/conformance/test_conformance.py::test_a[px4-firmware] - AssertionError: x",
        "ERROR tests/conformance/test_conformance.py::test_b[px4-firmware] - TimeoutError"]
    assert "[px4] 1 failed, 4 passed" in capsys.readouterr().out


def test_table_lists_flights_and_says_when_none(tmp_path) -> None:
    path = tmp_path / "flights.jsonl"
    assert run_all._table(path) == "no flights recorded"
    path.write_text(json.dumps({"firmware": "px4", "target": "sitl", "world": "forest_a",
                                "guid_timeout_s": None, "rc": 0, "reached": True,
                                "flight_time_s": 28.5521}) + "\n")
    with path.open("a") as out:  # a row without guid_timeout_s is listed too
        out.write(json.dumps({"firmware": "px4", "target": "sitl", "world": "forest_c",
                              "rc": 0}) + "\n")
    lines = run_all._table(path).splitlines()
    assert lines[0].startswith("firmware | target | world")
    assert lines[1].startswith("px4 | sitl | forest_a | None | 1 | 0 | None | True | 28.552")
    assert lines[2].startswith("px4 | sitl | forest_c | None | 1 | 0")


def test_failed_node_ids_split_at_the_first_separator() -> None:
    assert run_all.failed_node_ids([
        "FAILED tests/sitl/test_flights.py::test_flight[px4-forest_a-None-sitl] - assert (1 - 2)",
        "ERROR tests/conformance/test_conformance.py::test_b[px4-firmware]"]) == [
        "tests/sitl/test_flights.py::test_flight[px4-forest_a-None-sitl]",
        "tests/conformance/test_conformance.py::test_b[px4-firmware]"]


def _scripted_run(monkeypatch, script: list[dict[str, tuple[int, list[str]]]]) -> list[dict]:
    """run_all._run replaced by one that answers each call from ``script`` (part -> exit code,
    summary lines); returns the parts it was called with."""
    calls: list[dict] = []

    def fake(parts, out, env, argv, failures):
        calls.append(dict(parts))
        answer = script[len(calls) - 1]
        for name in parts:
            failures[name] = list(answer[name][1])
        return {name: answer[name][0] for name in parts}

    monkeypatch.setattr(run_all, "_run", fake)
    return calls


A = "FAILED tests/sitl/t.py::test_a[px4] - AssertionError: far"
B = "FAILED tests/sitl/t.py::test_b[px4] - AssertionError: near"


def test_only_the_failed_flights_fly_again_and_a_repeat_fails(monkeypatch, tmp_path) -> None:
    calls = _scripted_run(monkeypatch, [{"flights": (1, [A, B])},
                                        {"flights-rerun": (1, [B])}])
    report = {"flaky": [], "failed": []}
    codes = run_all._with_rerun({"flights": ["tests/sitl"]}, tmp_path, {}, [],
                                lambda args, ids: ids, report)
    assert calls[1] == {"flights-rerun": ["tests/sitl/t.py::test_a[px4]",
                                          "tests/sitl/t.py::test_b[px4]"]}
    assert codes == {"flights": 1}
    assert report == {"flaky": [f"[flights] {A}"], "failed": [f"[flights-rerun] {B}"]}


def test_a_conformance_group_runs_again_whole_and_passes(monkeypatch, tmp_path) -> None:
    calls = _scripted_run(monkeypatch, [{"px4": (1, [A]), "arducopter": (0, [])},
                                        {"px4-rerun": (0, [])}])
    report = {"flaky": [], "failed": []}
    parts = {"px4": ["-k", "px4", "tests/conformance"],
             "arducopter": ["-k", "arducopter", "tests/conformance"]}
    codes = run_all._with_rerun(parts, tmp_path, {}, [], lambda args, ids: args, report)
    assert calls[1] == {"px4-rerun": ["-k", "px4", "tests/conformance"]}
    assert codes == {"px4": 0, "arducopter": 0}
    assert report == {"flaky": [f"[px4] {A}"], "failed": []}


def test_no_rerun_when_pytest_itself_failed(monkeypatch, tmp_path) -> None:
    """Exit 2-5 (interrupted, internal error, usage, nothing collected) is not a flaky test."""
    calls = _scripted_run(monkeypatch, [{"flights": (4, [])}])
    report = {"flaky": [], "failed": []}
    assert run_all._with_rerun({"flights": ["tests/sitl"]}, tmp_path, {}, [],
                               lambda args, ids: ids, report) == {"flights": 4}
    assert len(calls) == 1 and report == {"flaky": [], "failed": []}


def test_the_table_numbers_a_flight_flown_again(tmp_path) -> None:
    path = tmp_path / "flights.jsonl"
    row = {"firmware": "px4", "target": "sitl", "world": "forest_c", "guid_timeout_s": None}
    path.write_text(json.dumps(row | {"rc": 7, "reason": "takeoff_timeout"}) + "\n"
                    + json.dumps(row | {"rc": 0, "reason": "reached"}) + "\n")
    lines = run_all._table(path).splitlines()
    assert lines[1].startswith("px4 | sitl | forest_c | None | 1 | 7 | takeoff_timeout")
    assert lines[2].startswith("px4 | sitl | forest_c | None | 2 | 0 | reached")


def test_a_rerun_that_broke_keeps_the_first_failures_and_fails(monkeypatch, tmp_path) -> None:
    """A rerun killed by a signal (negative code) is no pass: its part fails, and what
    failed first is not called flaky."""
    _scripted_run(monkeypatch, [{"flights": (1, [A]), "px4": (0, [])},
                                {"flights-rerun": (-9, [])}])
    report = {"flaky": [], "failed": []}
    codes = run_all._with_rerun({"flights": ["tests/sitl"], "px4": []}, tmp_path, {}, [],
                                lambda args, ids: ids, report)
    assert codes == {"flights": -9, "px4": 0}
    assert report == {"flaky": [], "failed": [f"[flights] {A} (rerun exit -9)"]}


def test_failed_node_ids_are_each_listed_once() -> None:
    assert run_all.failed_node_ids([A, A.replace("FAILED", "ERROR")]) == [
        "tests/sitl/t.py::test_a[px4]"]


def test_a_reported_flight_is_printed_and_added_to_the_results(tmp_path, monkeypatch,
                                                               capsys) -> None:
    from tests.sitl.harness import RESULTS_ENV, report_flight

    path = tmp_path / "flights.jsonl"
    monkeypatch.setenv(RESULTS_ENV, str(path))
    report_flight({"firmware": "px4", "rc": 0}, {"home": [1, 2]})
    report_flight({"firmware": "arducopter", "rc": 0})
    assert [json.loads(line) for line in path.read_text().splitlines()] == [
        {"firmware": "px4", "rc": 0}, {"firmware": "arducopter", "rc": 0}]
    assert 'SITL_FLIGHT {"firmware": "px4", "rc": 0, "home": [1, 2]}' in capsys.readouterr().out
