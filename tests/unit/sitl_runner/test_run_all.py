"""make test-sitl repeats the failed tests' summary lines at the end, where CI's excerpt is."""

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
        "FAILED tests/conformance/test_conformance.py::test_a[px4-firmware] - AssertionError: x\n"
        "ERROR tests/conformance/test_conformance.py::test_b[px4-firmware] - TimeoutError\n"
        "1 failed, 4 passed\n"), failures)
    assert failures == [
        "[px4] FAILED tests/conformance/test_conformance.py::test_a[px4-firmware]"
        " - AssertionError: x",
        "[px4] ERROR tests/conformance/test_conformance.py::test_b[px4-firmware] - TimeoutError"]
    assert "[px4] 1 failed, 4 passed" in capsys.readouterr().out


def test_table_lists_flights_and_says_when_none(tmp_path) -> None:
    path = tmp_path / "flights.jsonl"
    assert run_all._table(path) == "no flights recorded"
    path.write_text(json.dumps({"firmware": "px4", "target": "sitl", "world": "forest_a",
                                "guid_timeout_s": None, "rc": 0, "reached": True,
                                "flight_time_s": 28.5521}) + "\n")
    lines = run_all._table(path).splitlines()
    assert lines[0].startswith("firmware | target | world")
    assert lines[1].startswith("px4 | sitl | forest_a | None | 0 | None | True | 28.552")
