"""Conformance with a MAVLink client nobody here wrote: MAVSDK (PyPI mavsdk 4.x, native)
connects to scp-sim (PX4 personality), reads health / position / in-air, arms, takes off,
is refused OFFBOARD without a setpoint stream, flies offboard with set_velocity_ned in the
commanded direction, and offboard.stop() puts it in Hold."""

import asyncio
import json

import pytest

from tests.integration.support import SimProcess, free_udp_port

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import (  # noqa: E402
    OffboardAsync,
    OffboardError,
    VelocityNedYaw,
)
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

SPEED = 4.0


async def _until(agen, pred, timeout_s):
    async def first():
        async for x in agen:
            if pred(x):
                return x
        return None
    return await asyncio.wait_for(first(), timeout_s)


async def _fly(port):
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.COMPANION_COMPUTER)
    async with mavsdk.Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10.0)
        assert system is not None
        assert await system.has_autopilot()
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        health = await _until(tel.subscribe_health(),
                              lambda h: h.is_armable and h.is_global_position_ok, 10.0)
        assert health.is_local_position_ok
        pv0 = await tel.position_velocity_ned()
        assert abs(pv0.position.down_m) < 0.05
        assert not await tel.in_air()
        await act.arm()
        assert await _until(tel.subscribe_armed(), bool, 5.0)
        await act.takeoff()
        await _until(tel.subscribe_in_air(), bool, 5.0)
        await _until(tel.subscribe_position_velocity_ned(),
                     lambda pv: pv.position.down_m < -2.3, 10.0)
        assert await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 5.0)
        start = (await tel.position_velocity_ned()).position

        # PX4 refuses OFFBOARD until setpoints have streamed for about a second.
        await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        with pytest.raises(OffboardError):
            await off.start()
        await asyncio.sleep(1.5 / SPEED + 0.3)
        await off.start()
        await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.OFFBOARD, 5.0)
        await off.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 90.0))  # east
        await asyncio.sleep(4.0 / SPEED)
        moved = (await tel.position_velocity_ned()).position
        east, north = moved.east_m - start.east_m, moved.north_m - start.north_m
        assert east > 2.0 and abs(north) < 0.3
        heading = await tel.heading()
        assert abs(heading.heading_deg - 90.0) < 10.0

        await off.stop()
        assert await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 5.0)
        await asyncio.sleep(2.0 / SPEED)
        v = (await tel.position_velocity_ned()).velocity
        assert abs(v.east_m_s) < 0.2 and abs(v.north_m_s) < 0.2
        await act.land()
        await _until(tel.subscribe_armed(), lambda a: not a, 15.0)


def test_mavsdk_flies_offboard_on_scp_sim(tmp_path):
    port = free_udp_port()
    record = tmp_path / "flight.json"
    args = ["--world", "forest_b", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
            "--speed", str(SPEED), "--boot-time", "1", "--record", str(record)]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        asyncio.run(asyncio.wait_for(_fly(port), 40.0))
        assert sim.alive()
    log = sim.log_text()
    assert "mode AUTO.LOITER -> OFFBOARD" in log and "mode OFFBOARD -> AUTO.LOITER" in log
    assert "Traceback" not in log
    rec = json.loads(record.read_text())
    assert rec["summary"]["collisions"] == 0
    assert any(e["kind"] == "disarm" for e in rec["events"])
