"""docs/parameters.md: generated from the parameter dataclasses, complete, and current."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from companion.config.table import _probe_range, _rows, parameter_table, parameters_markdown

REPO = Path(__file__).resolve().parents[3]


def table_rows() -> list[list[str]]:
    lines = parameter_table().splitlines()[2:]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in lines]


def test_docs_parameters_md_is_up_to_date():
    current = (REPO / "docs" / "parameters.md").read_text(encoding="utf-8")
    assert current == parameters_markdown(), (
        "docs/parameters.md is stale: run python -m companion.config.table > docs/parameters.md")


def test_every_row_has_a_meaning_and_numbers_have_a_range():
    rows = table_rows()
    assert len(rows) > 80
    blank = [key for key, _, _, _, doc in rows if not doc]
    # the planner's dataclasses carry no field metadata yet (owned by the planner)
    assert all(key.startswith("planner.") for key in blank), blank
    assert len(blank) <= 2, blank
    for key, kind, _, limits, _ in rows:
        numbers = kind.startswith("list of") and kind != "list of str"
        if kind in ("float", "int", "float | None", "int | None") or numbers:
            assert limits, key


def test_ranges_and_choices_found_by_probing_the_validation():
    @dataclass(frozen=True)
    class Toy:
        gain: float = 1.0
        count: int = 3
        weights: tuple[float, float] = (1.0, 2.0)
        mode: str = "a"
        offset: float = 0.0

        def __post_init__(self) -> None:
            if not self.gain > 0:
                raise ValueError("gain must be > 0")
            if self.count < 2:
                raise ValueError("count must be >= 2")
            if min(self.weights) < 0:
                raise ValueError("weights must be >= 0")
            if self.mode not in ("a", "b"):
                raise ValueError(f"mode must be one of a, b; got {self.mode!r}")

    assert _probe_range(Toy, "gain", 1.0) == "(0, inf)"
    assert _probe_range(Toy, "count", 3) == "[2, inf)"
    assert _probe_range(Toy, "weights", (1.0, 2.0)) == "[0, inf)"
    assert _probe_range(Toy, "mode", "a") == "one of a, b"
    assert _probe_range(Toy, "offset", 0.0) == "(-inf, inf)"
    modes = {r[0]: r[1] for r in _rows(Toy, "toy")}
    assert modes["toy.mode"] == "one of a, b"
