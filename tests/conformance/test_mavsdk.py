"""Conformance with a MAVLink client nobody here wrote: MAVSDK's canonical offboard flow
(tests/conformance/mavsdk_flow.py) flies real PX4 SITL and scp-sim's PX4 personality alike,
each on a fresh boot, through the autopilot's second (ground-station) link."""

import subprocess
import sys

import pytest

from tests.conformance.targets import REPO, start_firmware, start_stand_in
from tests.conformance.test_conformance import _FIRMWARE

pytest.importorskip("mavsdk.asyncio")


@pytest.mark.parametrize("firmware", [
    pytest.param(True, id="px4-firmware", marks=_FIRMWARE),
    pytest.param(False, id="px4-scp-sim", marks=pytest.mark.slow),
])
def test_mavsdk_canonical_offboard_flow(tmp_path, firmware):
    target = (start_firmware if firmware else start_stand_in)("px4", tmp_path)
    try:
        url = target.gcs_url.replace("udpin:", "udpin://")
        proc = target.popen([sys.executable, "-m", "tests.conformance.mavsdk_flow", url],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
        out, _ = proc.communicate(timeout=180)
    finally:
        target.stop()
    print(out)
    assert proc.returncode == 0, out[-3000:]
    assert "offboard started after one setpoint" in out
