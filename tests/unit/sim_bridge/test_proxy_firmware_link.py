"""scp-sim proxy's autopilot side on udpin talks to the firmware only: a stranger's
datagrams are dropped unparsed and counted, and it receives nothing the proxy sends."""

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.bridge import open_link
from sim_bridge.mavlink.proxy import FIRMWARE_SILENT_S, FirmwareLink


def heartbeat(sysid: int, autopilot: int = mavlink.MAV_AUTOPILOT_PX4) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return bytes(mav.heartbeat_encode(2, autopilot, 0, 0, 4).pack(mav))


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.3)
    return s


def received(s: socket.socket) -> list[bytes]:
    out = []
    try:
        while True:
            out.append(s.recv(65535))
    except TimeoutError:
        return out


def recv_all(link: FirmwareLink, want: int) -> list:
    msgs: list = []
    for _ in range(100):
        msgs += link.recv()
        if len(msgs) >= want:
            break
        time.sleep(0.01)
    return msgs


def test_udpin_pins_the_firmware_and_ignores_strangers():
    probe = udp()
    port = probe.getsockname()[1]
    probe.close()
    clock = [0.0]
    link = FirmwareLink("autopilot", open_link(f"udpin:127.0.0.1:{port}"), clock=lambda: clock[0])
    firmware, stranger = udp(), udp()
    try:
        dest = ("127.0.0.1", port)
        stranger.sendto(b"junk", dest)  # before the firmware: not an autopilot, not heard
        stranger.sendto(heartbeat(77, mavlink.MAV_AUTOPILOT_INVALID), dest)  # a GCS
        firmware.sendto(heartbeat(1), dest)
        msgs = recv_all(link, 1)
        assert [(m.get_type(), m.get_srcSystem()) for m in msgs] == [("HEARTBEAT", 1)]
        assert link.firmware_addr == firmware.getsockname()
        assert link.rejected_address == 2
        stranger.sendto(heartbeat(66), dest)  # an "autopilot" at another address: dropped
        firmware.sendto(heartbeat(1), dest)
        msgs = recv_all(link, 1)
        assert [m.get_srcSystem() for m in msgs] == [1] and link.rejected_address == 3
        link.write(b"\xfd command")
        assert received(firmware) == [b"\xfd command"]
        assert received(stranger) == []  # it spoke to us, and hears nothing back
        # a firmware silent for FIRMWARE_SILENT_S (restarted on a new port) is found again
        clock[0] = FIRMWARE_SILENT_S + 0.1
        restarted = udp()
        restarted.sendto(heartbeat(1), dest)
        assert [m.get_srcSystem() for m in recv_all(link, 1)] == [1]
        assert link.firmware_addr == restarted.getsockname()
        restarted.close()
    finally:
        firmware.close()
        stranger.close()
        link.conn.close()


def test_with_a_key_only_a_heartbeat_signed_with_it_pins_the_firmware():
    from sim_bridge.mavlink.signing import AutopilotSigning

    key, wrong = bytes(range(32)), bytes(32)
    signing = AutopilotSigning(key)

    def signed(k: bytes) -> bytes:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        mav.signing.secret_key, mav.signing.sign_outgoing = k, True
        mav.signing.timestamp, mav.signing.link_id = 1, 1
        return bytes(mav.heartbeat_encode(2, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4)
                     .pack(mav))

    probe = udp()
    port = probe.getsockname()[1]
    probe.close()
    link = FirmwareLink("autopilot", open_link(f"udpin:127.0.0.1:{port}"),
                        pins=lambda m: signing.signed_by_key(bytes(m.get_msgbuf())))
    firmware, stranger = udp(), udp()
    try:
        dest = ("127.0.0.1", port)
        stranger.sendto(signed(wrong), dest)  # first, but with a wrong key: not the firmware
        stranger.sendto(heartbeat(1), dest)  # unsigned: neither
        firmware.sendto(signed(key), dest)
        msgs = recv_all(link, 1)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
        assert link.firmware_addr == firmware.getsockname() and link.rejected_address == 2
    finally:
        firmware.close()
        stranger.close()
        link.conn.close()
