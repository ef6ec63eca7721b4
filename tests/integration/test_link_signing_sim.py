"""Signing end to end on loopback: the daemon's link (require_signed) against scp-sim with
the same key, directly and through ``scp-sim proxy --signing-key``. Signed flight data is
taken, unsigned, wrongly signed and replayed frames are dropped and counted, everything we
send is signed (scp-sim answers it), and scp-sim itself ignores commands that are not signed
with its key, as a keyed ArduPilot does; a SETUP_SIGNING installs the key on the stand-in."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.link import LinkParams, MavlinkLink
from companion.link import events as ev
from companion.link.signing import SigningParams, unix_to_ticks
from companion.perception import ObstacleScan
from tests.integration.support import SimProcess, client, free_udp_port, wait_msg

KEY = bytes.fromhex("a5" * 16 + "3c" * 16)
WRONG = bytes(32)[:-1] + b"\x01"


def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "signing.key"
    path.write_text(KEY.hex() + "\n")
    path.chmod(0o600)
    return path


def signed_link(tmp_path: Path, port: int, peers: tuple[str, ...] = ()) -> MavlinkLink:
    signing = SigningParams(key_file=str(key_file(tmp_path)), require_signed=True,
                            timestamp_file=str(tmp_path / "ts"))
    return MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}", allow_peers=peers,
                                  signing=signing))


def poll_until(link: MavlinkLink, predicate: Callable[[list], bool], timeout_s: float,
               what: str, sims: tuple[SimProcess, ...] = ()) -> list:
    events: list = []
    deadline = time.monotonic() + timeout_s
    while not predicate(events):
        for s in sims:
            assert s.alive(), s.log_text()
        assert time.monotonic() < deadline, f"timed out waiting for {what}: {link.counters}"
        events.extend(link.poll(0.05))
    return events


def forged(key: bytes | None, ticks: int, kind: str = "heartbeat", link_id: int = 0) -> bytes:
    """A frame from the autopilot's identity (1/1), signed with key at ticks, or unsigned."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, ticks
    if kind == "heartbeat":  # "the autopilot left GUIDED": a takeover the daemon would obey
        return mav.heartbeat_encode(2, 3, 0x81, 9, 4).pack(mav)
    return mav.obstacle_distance_encode(0, 0, [50] * 72, 5, 20, 1000).pack(mav)


def test_daemon_link_and_scp_sim_signed(tmp_path):
    port, gcs_port = free_udp_port(), free_udp_port()
    injector = client(free_udp_port(), sysid=1, compid=1)   # on the link's allow_peers
    inj_addr = f"127.0.0.1:{injector.port.getsockname()[1]}"
    gcs = client(gcs_port, sysid=255, compid=190)
    args = ["--world", "forest_a", "--autopilot", "ardupilot", "--connect",
            f"udpout:127.0.0.1:{port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}",
            "--boot-time", "0.5", "--duration", "60", "--signing-key",
            str(key_file(tmp_path)), "--log-level", "INFO"]
    link = signed_link(tmp_path, port, peers=(inj_addr,))
    with SimProcess(args, tmp_path / "sim.log") as sim:
        link.open()
        try:
            events = poll_until(link, lambda evs: any(isinstance(e, ev.Odometry) for e in evs)
                                and any(isinstance(e, ObstacleScan) for e in evs),
                                10.0, "signed odometry and scans", (sim,))
            assert link.connected and link.autopilot_kind == "ardupilot"
            assert link.counters["signing_good"] > 10
            # our command is signed: scp-sim (which drops unsigned ones) answers it
            assert link.send_command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (148,))
            poll_until(link, lambda evs: any(isinstance(e, ev.CommandAck) and e.command == 512
                                             for e in evs), 3.0, "ACK of our signed command")
            # strangers from an allowed address: unsigned, wrong key, replayed, too old
            now = link.signing.timestamp
            peer = ("127.0.0.1", port)
            for buf in (forged(None, 0), forged(WRONG, now + 10),
                        forged(KEY, 1),                                    # replay of 1/1
                        forged(KEY, now - 120 * 100_000, link_id=9),       # new stream, old
                        forged(None, 0, "scan"), forged(WRONG, now + 11, "scan")):
                injector.port.sendto(buf, peer)
            events = poll_until(link, lambda evs: sum(
                link.counters[f"rejected_signing_{r}"]
                for r in ("unsigned", "bad_signature", "replay", "old_timestamp")) >= 6,
                3.0, "the forged frames")
            c = link.counters
            assert (c["rejected_signing_unsigned"], c["rejected_signing_bad_signature"],
                    c["rejected_signing_replay"], c["rejected_signing_old_timestamp"]) == \
                (2, 2, 1, 1)
            # none of them reached the daemon: no stranger heartbeat says "mode 9, armed"
            assert not [e for e in events if isinstance(e, ev.VehicleStatus)
                        and e.custom_mode == 9]
            assert link.connected
            # scp-sim's side: an unsigned and a wrong-key command get no answer, a signed one
            # does; its telemetry to the ground station is signed too
            wait_msg(gcs, "HEARTBEAT", 3.0)
            assert gcs.mav.signing.sig_count > 0    # frames carried a signature
            for key in (None, WRONG, KEY):
                if key is not None:
                    gcs.setup_signing(key, sign_outgoing=True,
                                      allow_unsigned_callback=lambda *_: True)
                gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                          148, 0, 0, 0, 0, 0, 0)
                got = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5)
                assert (got is not None) == (key == KEY), key
        finally:
            link.close()
        sim.stop()
        log = sim.log_text()
    assert "signing: dropped a unsigned COMMAND_LONG on link=gcs" in log
    assert "'unsigned': 1" in log and "'bad_signature': 1" in log
    assert "Traceback" not in log
    # the timestamp we used is on disk, at least the clock at the start
    assert int((tmp_path / "ts").read_text()) >= unix_to_ticks(time.time() - 60)


def test_proxy_signs_its_scans_and_drops_unsigned_commands(tmp_path):
    p_ap, p_comp = free_udp_port(), free_udp_port()
    key = str(key_file(tmp_path))
    ap_args = ["--world", "forest_a", "--autopilot", "ardupilot", "--connect",
               f"udpout:127.0.0.1:{p_ap}", "--boot-time", "0.5", "--signing-key", key,
               "--duration", "60"]
    px_args = ["proxy", "--world", "forest_a", "--autopilot-url", f"udpin:127.0.0.1:{p_ap}",
               "--companion-url", f"udpout:127.0.0.1:{p_comp}", "--signing-key", key]
    link = signed_link(tmp_path, p_comp)
    stranger = client(free_udp_port(), sysid=1, compid=1)
    with SimProcess(px_args, tmp_path / "proxy.log") as proxy, \
            SimProcess(ap_args, tmp_path / "ap.log") as ap:
        link.open()
        try:
            poll_until(link, lambda evs: any(isinstance(e, ObstacleScan) for e in evs),
                       10.0, "the proxy's signed scans", (proxy, ap))
            assert link.connected and link.counters["rejected_signing_unsigned"] == 0
            # a stranger on the autopilot's side of the proxy: the proxy talks to the
            # firmware's address only and drops its datagrams before parsing (were they
            # forwarded, they would arrive from the proxy's address like the firmware's
            # frames, and only the signature would tell them apart)
            for _ in range(3):
                stranger.port.sendto(forged(WRONG, link.signing.timestamp + 5, "scan"),
                                     ("127.0.0.1", p_ap))
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                link.poll(0.05)
            assert link.counters["rejected_signing_bad_signature"] == 0
            # our commands go through the proxy's check and reach the autopilot
            assert link.send_command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (148,))
            poll_until(link, lambda evs: any(isinstance(e, ev.CommandAck) and e.command == 512
                                             for e in evs), 3.0, "ACK through the proxy")
            # a command unsigned (signing switched off on our socket for one frame) is
            # dropped by the proxy: no answer (a command of its own, so that late ACKs of
            # the link's stream requests cannot be mistaken for one)
            link._conn.mav.signing.sign_outgoing = False
            link.send_command_long(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))
            link._conn.mav.signing.sign_outgoing = True
            events = []
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                events += link.poll(0.05)
            assert not [e for e in events if isinstance(e, ev.CommandAck) and e.command ==
                        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES]
        finally:
            link.close()
        time.sleep(0.2)
        proxy.stop()
        text = proxy.log_text()
    assert "signing: dropped a unsigned COMMAND_LONG on link=companion" in text
    assert "link=autopilot dropping datagrams from 127.0.0.1" in text
    assert "Traceback" not in text + ap.log_text()


def test_setup_signing_installs_the_key_on_the_ardupilot_stand_in_and_zeros_remove_it(
        tmp_path):
    gcs_port = free_udp_port()
    gcs = client(gcs_port, sysid=255, compid=190)
    args = ["--world", "forest_a", "--autopilot", "ardupilot", "--connect",
            f"udpout:127.0.0.1:{free_udp_port()}", "--gcs", f"udpout:127.0.0.1:{gcs_port}",
            "--boot-time", "0.5", "--duration", "30"]

    def next_heartbeat_signed() -> bool:
        gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)   # let one go by
        hb = wait_msg(gcs, "HEARTBEAT", 3.0)
        return bytes(hb.get_msgbuf())[2] & 0x01 == 1

    with SimProcess(args, tmp_path / "sim.log") as sim:
        assert not next_heartbeat_signed()
        ticks = unix_to_ticks(time.time())
        gcs.mav.setup_signing_send(1, 1, KEY, ticks)
        assert next_heartbeat_signed()
        gcs.setup_signing(KEY, sign_outgoing=True, initial_timestamp=ticks + 1000)
        hb = wait_msg(gcs, "HEARTBEAT", 3.0)
        assert hb.get_signed()                       # with this key
        gcs.mav.setup_signing_send(1, 1, bytes(32), 0)   # signed, all zero: off
        gcs.disable_signing()
        assert not next_heartbeat_signed()
        sim.stop()
        assert "signing key installed by SETUP_SIGNING from 255/190" in sim.log_text()
        assert "signing turned off by SETUP_SIGNING" in sim.log_text()


@pytest.mark.slow
def test_daemon_flies_forest_a_signed_on_scp_sim(tmp_path):
    """The whole daemon, require_signed, against scp-sim's keyed ArduPilot: reached, and
    neither side refused a frame of the other."""
    import json
    import subprocess
    import sys

    import yaml

    from companion.cli.processes import stop_process

    repo = Path(__file__).resolve().parents[2]
    bindir = Path(sys.executable).parent
    key = key_file(tmp_path)
    mission = yaml.safe_load((repo / "configs" / "sim.yaml").read_text())
    mission.setdefault("connection", {})["signing"] = {
        "key_file": str(key), "require_signed": True, "timestamp_file": str(tmp_path / "ts")}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(mission))
    port = free_udp_port()
    with SimProcess(["--world", "forest_a", "--autopilot", "ardupilot", "--connect",
                     f"udpout:127.0.0.1:{port}", "--boot-time", "2", "--signing-key", str(key),
                     "--record", str(tmp_path / "record.json")],
                    tmp_path / "sim.log") as sim:
        daemon = subprocess.Popen(
            [str(bindir / "scp-companion"), "run", "--config", str(tmp_path / "m.yaml"),
             "--connect", f"udpin:127.0.0.1:{port}", "--goal", "18,0,1.5",
             "--summary-json", str(tmp_path / "summary.json"), "--timeout-s", "120"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            rc = daemon.wait(180)
        finally:
            stop_process(daemon)
        sim.stop()
        log = sim.log_text()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert rc == 0 and summary["reached"], summary
    assert not [k for k in summary["rejected"] if "signing" in k], summary["rejected"]
    assert "signing=on" in log and "signing: dropped" not in log, log[-2000:]
    print("SIGNED_FLIGHT", json.dumps({k: summary[k] for k in (
        "flight_time_s", "min_clearance_m", "setpoints_sent", "rejected")}))
