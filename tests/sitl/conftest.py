"""Real firmware tests (``make test-sitl``): every test here needs the SITL folder
(``../shared/sitl`` or ``$SCP_SITL_DIR``) and root for PX4's network namespaces, and is
skipped with the reason when either is missing."""

import pytest

from sim_bridge.sitl.firmware import missing_reason


def pytest_collection_modifyitems(config, items):
    reason = missing_reason()
    for item in items:
        if "tests/sitl/" in str(item.fspath).replace("\\", "/"):
            item.add_marker(pytest.mark.sitl)
            if reason is not None:
                item.add_marker(pytest.mark.skip(reason=reason))
