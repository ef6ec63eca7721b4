"""Every methods file under configs/bench loads: names, planners and limits all check."""

from pathlib import Path

import pytest

from companion.bench.table import load_methods

BENCH = Path(__file__).resolve().parents[3] / "configs" / "bench"


@pytest.mark.parametrize("path", sorted(BENCH.glob("*.yaml")), ids=lambda p: p.name)
def test_methods_file_loads(path):
    assert load_methods(path)
