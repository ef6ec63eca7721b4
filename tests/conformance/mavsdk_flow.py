"""MAVSDK's canonical offboard flow against one PX4 (firmware or scp-sim), as a program so
that it can run inside the firmware's network namespace:

    python -m tests.conformance.mavsdk_flow udpin://127.0.0.1:14550

Connects as a companion computer, waits for health, arms, takes off, then
``set_velocity_ned`` and ``offboard.start()`` at once (no warm-up stream), flies east,
``offboard.stop()`` (Hold) and lands. Exit 0 when every step did what MAVSDK expects; a
failed step raises (exit 1 with the traceback).
"""

from __future__ import annotations

import asyncio
import sys

import mavsdk.asyncio as mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync


async def _until(agen, pred, timeout_s):
    async def first():
        async for x in agen:
            if pred(x):
                return x
        return None
    return await asyncio.wait_for(first(), timeout_s)


def step(text: str) -> None:
    print(f"mavsdk: {text}", flush=True)


async def fly(url: str) -> None:
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.COMPANION_COMPUTER)
    async with mavsdk.Mavsdk(cfg) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=30.0)
        assert system is not None and await system.has_autopilot()
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        health = await _until(tel.subscribe_health(),
                              lambda h: h.is_armable and h.is_global_position_ok, 60.0)
        assert health.is_local_position_ok
        step("healthy")
        assert not await tel.in_air()
        await act.arm()
        assert await _until(tel.subscribe_armed(), bool, 5.0)
        await act.takeoff()
        await _until(tel.subscribe_in_air(), bool, 10.0)
        await _until(tel.subscribe_position_velocity_ned(),
                     lambda pv: pv.position.down_m < -2.0, 30.0)
        assert await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 10.0)
        step("airborne in Hold")
        start = (await tel.position_velocity_ned()).position
        await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await off.start()  # at once: PX4 needs only a fresh setpoint
        await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.OFFBOARD, 5.0)
        step("offboard started after one setpoint")
        await off.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 90.0))  # east, nose east
        await asyncio.sleep(5.0)
        moved = (await tel.position_velocity_ned()).position
        east, north = moved.east_m - start.east_m, moved.north_m - start.north_m
        step(f"moved east {east:.2f} m, north {north:.2f} m")
        assert east > 2.5 and abs(north) < 0.5 * east
        heading = (await tel.heading()).heading_deg
        assert abs(heading - 90.0) < 15.0, heading
        await off.stop()
        assert await _until(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 5.0)
        await asyncio.sleep(3.0)
        v = (await tel.position_velocity_ned()).velocity
        step(f"Hold after offboard.stop(): speed {abs(v.east_m_s) + abs(v.north_m_s):.2f} m/s")
        assert abs(v.east_m_s) < 0.5 and abs(v.north_m_s) < 0.5  # PX4 SIH drifts a little
        await act.land()
        await _until(tel.subscribe_armed(), lambda a: not a, 40.0)
        step("landed and disarmed")


def main() -> int:
    asyncio.run(asyncio.wait_for(fly(sys.argv[1]), 150.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
