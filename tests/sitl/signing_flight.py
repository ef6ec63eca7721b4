"""Issue 13's signed flight on real ArduCopter SITL, and what each firmware does with signing.

ArduCopter gets three MAVLink links: SERIAL0 (channel 0, which ArduPilot trusts unsigned,
as USB on a flight controller) for this script as the ground station that installs the key
with SETUP_SIGNING; SERIAL1 (channel 1, a telemetry port) for ``scp-sim proxy
--signing-key`` and the daemon behind it (``connection.signing``, ``require_signed: true``);
SERIAL2 (channel 2) for probes and for a stranger holding a wrong key. The script measures
what the firmware signs and what it answers (unsigned, wrong key, right key, a replay, right
key but a timestamp of the wall clock just after the key was installed), then the daemon
flies forest_a while the stranger keeps sending wrongly signed LAND commands to the firmware
and wrongly signed HEARTBEATs and scans into the proxy (which drops them: they come from
another address than the firmware's); at the end,
armed, a new SETUP_SIGNING. PX4: the SITL build here (2025-02) predates MAV_SIGN_CFG:
``probe_px4`` measures that it neither signs nor checks.

    python -m tests.sitl.signing_flight {arducopter|px4} [OUT_DIR]
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.cli.processes import free_udp_port, stop_process
from companion.link.signing import unix_to_ticks
from sim_bridge.physics.world import load_world
from sim_bridge.sitl import firmware as fw
from tests.sitl.harness import BIN, REPO, SitlFlight, _instances, _result, _wait

WORLD = "forest_a"
AUTOPILOT_VERSION = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION


@dataclass
class SignedFlight:
    """The flight and every measurement of the firmware's signing."""

    flight: SitlFlight | None
    facts: dict[str, Any] = field(default_factory=dict)


def _key_file(path: Path, key: bytes) -> Path:
    path.write_text(key.hex() + "\n")
    path.chmod(0o600)
    return path


def _drain(conn: Any) -> None:
    while conn.recv_match(blocking=False) is not None:
        pass


def _signed_share(conn: Any, seconds: float) -> dict[str, Any]:
    """What arrives on conn for a while (after the backlog is dropped): frames, how many were
    signed, the link ids seen."""
    _drain(conn)
    total, signed, link_ids = 0, 0, Counter()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is None or m.get_type() == "BAD_DATA":
            continue
        buf = bytes(m.get_msgbuf())
        total += 1
        if buf[0] == 0xFD and buf[2] & 0x01:
            signed += 1
            link_ids[buf[-13]] += 1
    return {"frames": total, "signed": signed, "link_ids": dict(link_ids)}


def _acked(conn: Any, send: Any, timeout_s: float = 1.5) -> bool:
    """Whether a COMMAND_ACK for REQUEST_MESSAGE comes back after send()."""
    _drain(conn)
    send()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if m is not None and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return True
    return False


def _request(conn: Any) -> None:
    conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION,
                               0, 0, 0, 0, 0, 0)


def _sign(conn: Any, key: bytes | None, timestamp: int | None = None) -> None:
    if key is None:
        conn.disable_signing()
    else:
        conn.setup_signing(key, sign_outgoing=True, initial_timestamp=timestamp,
                           allow_unsigned_callback=lambda *_: True, link_id=0)


def _wait_heartbeat(conn: Any, timeout_s: float) -> None:
    if conn.wait_heartbeat(timeout=timeout_s) is None:
        raise AssertionError(f"no HEARTBEAT within {timeout_s} s")


def _probes(gcs: Any, probe: Any, key: bytes, wrong: bytes) -> dict[str, Any]:
    """Install the key over SERIAL0 and measure what the firmware does (SERIAL2 unless
    named)."""
    f: dict[str, Any] = {}
    f["before_key_serial2"] = _signed_share(probe, 1.0)
    f["before_key_unsigned_acked"] = _acked(probe, lambda: _request(probe))
    t0 = unix_to_ticks(time.time())
    gcs.mav.setup_signing_send(1, 1, key, t0)
    time.sleep(0.5)
    f["after_key_serial0"] = _signed_share(gcs, 2.0)
    f["after_key_serial2"] = _signed_share(probe, 2.0)
    f["unsigned_acked"] = _acked(probe, lambda: _request(probe))
    f["unsigned_acked_serial0"] = _acked(gcs, lambda: _request(gcs))
    _sign(probe, wrong, unix_to_ticks(time.time()) + 120 * 100_000)
    f["wrong_key_acked"] = _acked(probe, lambda: _request(probe))
    # the right key with the wall clock as timestamp: ArduPilot started its own at the
    # installed timestamp + 60 s, so a new stream of "now" is more than a minute behind
    _sign(probe, key, unix_to_ticks(time.time()))
    f["right_key_wall_clock_acked"] = _acked(probe, lambda: _request(probe))
    # ... and after hearing the firmware's signed frames (pymavlink takes their timestamp)
    _sign(probe, key, 0)
    heard = _signed_share(probe, 0.5)
    f["firmware_timestamp_ahead_of_wall_s"] = round(
        (probe.mav.signing.timestamp - unix_to_ticks(time.time())) / 100_000, 1)
    sent: list[bytes] = []
    probe_write = probe.write

    def request_and_keep() -> None:
        probe.write = lambda buf: (sent.append(bytes(buf)), probe_write(buf))
        _request(probe)
        probe.write = probe_write
    f["right_key_learned_acked"] = _acked(probe, request_and_keep) and heard["signed"] > 0
    f["replay_acked"] = _acked(probe, lambda: probe_write(sent[-1])) if sent else None
    f["setup_signing_timestamp"] = t0
    return f


def _stranger(fwlink: Any, proxy_port: int, wrong: bytes, stop: threading.Event,
              counts: Counter) -> None:
    """Until stop, every 0.25 s: a wrongly signed and an unsigned LAND command to the firmware
    on SERIAL2 (fwlink, the probes' link), and a wrongly signed HEARTBEAT (armed, mode LAND)
    and a scan with a trunk 0.4 m away in every direction into the proxy's autopilot port
    (which talks to the firmware's address only and drops them unparsed; were they forwarded,
    they would reach the daemon from the proxy's address like the firmware's frames)."""
    _sign(fwlink, wrong, unix_to_ticks(time.time()) + 120 * 100_000)
    spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    spoof.signing.secret_key, spoof.signing.sign_outgoing = wrong, True
    spoof.signing.timestamp = unix_to_ticks(time.time()) + 120 * 100_000
    unsigned = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        while not stop.wait(0.25):
            while fwlink.recv_match(blocking=False) is not None:
                pass
            try:
                fwlink.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0,
                                             0, 0, 0)
                fwlink.write(unsigned.command_long_encode(
                    1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0).pack(unsigned))
                counts["land_to_firmware"] += 2
            except OSError:
                pass
            for msg in (spoof.heartbeat_encode(2, 3, 0x81, 9, 4),
                        spoof.obstacle_distance_encode(0, 0, [40] * 72, 5, 20, 1000)):
                sock.sendto(msg.pack(spoof), ("127.0.0.1", proxy_port))
                counts["to_daemon"] += 1
    finally:
        sock.close()


def _mission(tmp: Path, key_file: Path) -> Path:
    data = yaml.safe_load((REPO / "configs" / "sim.yaml").read_text())
    data["autopilot"] = {"ardupilot_guid_timeout_s": 1.0}
    data.setdefault("connection", {})["signing"] = {
        "key_file": str(key_file), "require_signed": True,
        "timestamp_file": str(tmp / "signing-timestamp")}
    path = tmp / "mission.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def fly_signed_arducopter(tmp: Path, timeout_s: float = 150.0) -> SignedFlight:
    """Key ArduCopter SITL over SERIAL0, measure, fly forest_a signed through the proxy on
    SERIAL1 with a stranger on SERIAL2, then try a new key while armed."""
    tmp.mkdir(parents=True, exist_ok=True)
    key, wrong = os.urandom(32), os.urandom(32)
    key_file = _key_file(tmp / "signing.key", key)
    p_gcs, p_proxy, p_probe, p_daemon = (free_udp_port() for _ in range(4))
    # SERIAL3 is SITL's GPS: the third MAVLink link is SERIAL2 (probes, then the stranger)
    firmware = fw.start_arducopter(tmp / "firmware", port=p_gcs, instance=next(_instances),
                                   params={"GUID_TIMEOUT": 1.0}, gcs_port=p_proxy,
                                   serial_ports={2: p_probe})
    procs: list[subprocess.Popen] = []
    logs: list[Any] = []
    stop = threading.Event()
    stranger_counts: Counter = Counter()
    result = SignedFlight(None)
    rc = -1
    try:
        gcs = firmware.connect(f"udpin:127.0.0.1:{p_gcs}", sysid=245, compid=190)
        probe = firmware.connect(f"udpin:127.0.0.1:{p_probe}", sysid=246, compid=190)
        _wait_heartbeat(gcs, 30.0)
        _wait_heartbeat(probe, 10.0)
        result.facts.update(_probes(gcs, probe, key, wrong))
        logs.append((tmp / "proxy.log").open("w"))
        procs.append(subprocess.Popen(
            [str(BIN / "scp-sim"), "proxy", "--world", WORLD,
             "--autopilot-url", f"udpin:127.0.0.1:{p_proxy}",
             "--companion-url", f"udpout:127.0.0.1:{p_daemon}", "--signing-key", str(key_file),
             "--record", str(tmp / "record.json"), "--log-level", "INFO"],
            cwd=REPO, stdout=logs[-1], stderr=subprocess.STDOUT))
        goal = load_world(WORLD).goal
        logs.append((tmp / "companion.err").open("w"))
        logs.append((tmp / "companion.out").open("w"))
        daemon = subprocess.Popen(
            [str(BIN / "scp-companion"), "run", "--config", str(_mission(tmp, key_file)),
             "--connect", f"udpin:127.0.0.1:{p_daemon}",
             "--goal", f"{goal[0]:g},{goal[1]:g},{goal[2]:g}", "--log-dir", str(tmp / "logs"),
             "--summary-json", str(tmp / "summary.json"), "--timeout-s", str(timeout_s)],
            cwd=REPO, stdout=logs[-1], stderr=logs[-2])
        procs.append(daemon)
        thread = threading.Thread(target=_stranger,
                                  args=(probe, p_proxy, wrong, stop, stranger_counts))
        thread.start()
        rc = _wait(daemon, timeout_s)
        stop.set()
        thread.join(5.0)
        result.facts["stranger_sent"] = dict(stranger_counts)
        # armed after the daemon's exit: a new key is refused
        _drain(gcs)
        gcs.mav.setup_signing_send(1, 1, wrong, unix_to_ticks(time.time()))
        texts = []
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            m = gcs.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=0.1)
            if m is not None and m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            elif m is not None and m.get_srcComponent() == 1:
                result.facts["armed_at_end"] = bool(m.base_mode & 0x80)
                result.facts["mode_at_end"] = m.custom_mode
        result.facts["setup_signing_armed_texts"] = texts
    finally:
        stop.set()
        for proc in reversed(procs):
            stop_process(proc)
        firmware.stop()
        for f in logs:
            f.close()
    result.flight = _result("arducopter", "sitl", f"{WORLD} (signed)", rc, tmp)
    out = (tmp / "companion.out").read_text() if (tmp / "companion.out").is_file() else ""
    result.facts["daemon_signing_lines"] = [line.split(": ", 1)[-1] for line in
                                            out.splitlines() if "signing" in line][:4]
    text = (tmp / "proxy.log").read_text() if (tmp / "proxy.log").is_file() else ""
    stops = [line for line in text.splitlines() if "signing_rejected=" in line]
    result.facts["proxy_rejected"] = [
        line.split("signing_rejected=")[-1].split(" rejected_address=")[0].strip()
        for line in stops]
    result.facts["proxy_rejected_address"] = [
        int(line.split("rejected_address=")[-1]) for line in stops if "rejected_address=" in line]
    return result


def probe_px4(tmp: Path) -> dict[str, Any]:
    """What PX4 SITL here does with signing: does it sign, does SETUP_SIGNING change that,
    does it answer unsigned and wrongly signed commands after one."""
    key, wrong = os.urandom(32), os.urandom(32)
    f: dict[str, Any] = {}
    with fw.start_px4(tmp / "firmware") as firmware:
        conn = firmware.connect(firmware.url, sysid=245, compid=190)
        _wait_heartbeat(conn, 30.0)
        f["before_key"] = _signed_share(conn, 1.0)
        conn.mav.setup_signing_send(1, 1, key, unix_to_ticks(time.time()))
        time.sleep(1.0)
        f["after_key"] = _signed_share(conn, 1.0)
        f["unsigned_acked"] = _acked(conn, lambda: _request(conn))
        _sign(conn, wrong, unix_to_ticks(time.time()))
        f["wrong_key_acked"] = _acked(conn, lambda: _request(conn))
        _sign(conn, key, unix_to_ticks(time.time()))
        f["right_key_acked"] = _acked(conn, lambda: _request(conn))
        conn.close()
        for require in (False, True):
            f[f"daemon_link_require_signed_{str(require).lower()}"] = _px4_link(
                firmware, tmp, require)
    return f


def _px4_link(firmware: fw.Firmware, tmp: Path, require_signed: bool) -> dict[str, Any]:
    """The daemon's link with a key on PX4's onboard port for 3 s: connected or not, odometry,
    the ACK of a signed command, and the signing counters."""
    from companion.link import LinkParams, MavlinkLink
    from companion.link import events as ev
    from companion.link.signing import SigningParams

    key_file = _key_file(tmp / f"px4-{require_signed}.key", os.urandom(32))
    params = LinkParams(url=fw.PX4_ONBOARD_URL, signing=SigningParams(
        key_file=str(key_file), require_signed=require_signed,
        timestamp_file=str(tmp / f"px4-{require_signed}.ts")))
    with firmware.sockets():
        link = MavlinkLink(params)
        link.open()
    kinds: Counter = Counter()
    try:
        deadline = time.monotonic() + 3.0
        asked = False
        while time.monotonic() < deadline:
            for e in link.poll(0.05):
                kinds[type(e).__name__] += 1
            if link.connected and not asked:
                asked = link.send_command_long(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                               (AUTOPILOT_VERSION,))
    finally:
        link.close()
    return {"connected": link.connected, "odometry": kinds[ev.Odometry.__name__],
            "acks": kinds[ev.CommandAck.__name__],
            "counters": {k: v for k, v in link.counters.items() if "signing" in k}}


def main(argv: list[str]) -> int:
    kind = argv[0] if argv else "arducopter"
    out = Path(argv[1] if len(argv) > 1 else "sitl-results/signing")
    reason = fw.missing_reason()
    if reason is not None:
        print(f"skipped: {reason}")
        return 0
    if kind == "px4":
        print(json.dumps(probe_px4(out / "px4"), indent=1))
        return 0
    r = fly_signed_arducopter(out / "arducopter")
    print(json.dumps(r.facts, indent=1))
    if r.flight is not None:
        print(json.dumps(r.flight.row() | {"rejected": r.flight.summary.get("rejected")}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
