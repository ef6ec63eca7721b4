"""systemd must not restart the daemon after a deliberate end (it would take the vehicle back)."""

from pathlib import Path

from companion.daemon import EXIT_CODES

UNIT = Path(__file__).resolve().parents[3] / "systemd" / "scp-companion.service"
DELIBERATE = ("pilot_takeover", "link_lost", "geofence", "not_armable", "arm_refused",
              "takeoff_timeout", "engage_refused", "disarmed", "landed", "no_progress")


def unit_values(key: str) -> list[str]:
    out = []
    for line in UNIT.read_text().splitlines():
        name, sep, value = line.partition("=")
        if sep and name.strip() == key:
            out += value.split()
    return out


def test_deliberate_exits_are_never_restarted():
    assert unit_values("Restart") == ["on-failure"]
    prevented = {int(v) for v in unit_values("RestartPreventExitStatus")}
    for reason in DELIBERATE:
        assert EXIT_CODES[reason] in prevented, reason
    # crashes and a hung planner are still restarted
    assert EXIT_CODES["error"] not in prevented
