"""MAVSDK (the native library, as apps use it) against `veg sim` + `veg companion` over real
sockets: telemetry, health, arm, take off, land, disarm."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import time

import pytest

from tests.netutil import REPO, VEG, free_port

pytestmark = [pytest.mark.sitl, pytest.mark.slow]




async def _first(gen, timeout_s=10.0):
    async def get():
        async for v in gen:
            return v
    return await asyncio.wait_for(get(), timeout_s)


async def _until(gen, pred, timeout_s):
    async def get():
        async for v in gen:
            if pred(v):
                return v
    return await asyncio.wait_for(get(), timeout_s)


async def _flight(api_port: int) -> dict:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await m.add_any_connection(f"udpin://0.0.0.0:{api_port}")
        system = await m.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        tel, act = TelemetryAsync(system), ActionAsync(system)
        out = {"attitude": await _first(tel.subscribe_attitude_euler()),
               "mode": await _first(tel.subscribe_flight_mode()),
               "battery": await _first(tel.subscribe_battery()),
               "position": await _first(tel.subscribe_position_velocity_ned())}
        out["health"] = await _until(tel.subscribe_health(), lambda h: h.is_armable, 15)
        out["home"] = await _first(tel.subscribe_home())  # GPS-free: the companion's anchor
        # the mission protocol, served by the companion in the autopilot's name
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.plugins.mission import MissionItem, MissionPlan

        mission = MissionAsync(system)
        h = out["home"]
        plan = MissionPlan([MissionItem(latitude_deg=h.latitude_deg + 1e-5 * k,
                                        longitude_deg=h.longitude_deg, relative_altitude_m=1.5,
                                        speed_m_s=0.8, is_fly_through=True)
                            for k in range(3)])
        await asyncio.wait_for(mission.upload_mission(plan), 20)
        back = await asyncio.wait_for(mission.download_mission(), 20)
        out["mission"] = [(round(i.latitude_deg, 6), round(i.relative_altitude_m, 2))
                          for i in back.mission_items]
        out["mission_sent"] = [(round(i.latitude_deg, 6), 1.5) for i in plan.mission_items]
        await act.arm()
        await _until(tel.subscribe_armed(), bool, 5)
        # start the mission as apps do: the companion starts its executor and answers
        await asyncio.wait_for(mission.start_mission(), 10)
        out["climbed"] = await _until(tel.subscribe_position_velocity_ned(),
                                      lambda p: p.position.down_m < -1.2, 20)
        out["in_air"] = await _first(tel.subscribe_in_air())
        out["progress"] = await _until(mission.subscribe_mission_progress(),
                                       lambda pr: pr.total > 0 and pr.current >= pr.total - 1,
                                       40)
        out["north_m"] = (await _first(tel.subscribe_position_velocity_ned())).position.north_m
        await act.land()
        out["disarmed"] = await _until(tel.subscribe_armed(), lambda a: not a, 30)
        return out
    finally:
        m.destroy()


def test_mavsdk_reads_telemetry_arms_takes_off_and_lands(tmp_path):
    fc_port, api_port = free_port(), free_port(socket.SOCK_DGRAM)
    sim = subprocess.Popen([*VEG, "sim", "--world", "field", "--mocap", "--duration", "90",
                            "--fc", f"tcpin:127.0.0.1:{fc_port}", "--out", str(tmp_path / "s")],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--api", f"udpout:127.0.0.1:{api_port}", "--duration", "80"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = asyncio.run(asyncio.wait_for(_flight(api_port), 120))
    finally:
        comp.terminate()
        sim.terminate()
        comp.wait(timeout=20)
        sim.wait(timeout=20)
    from mavsdk.plugins.telemetry import FlightMode

    assert abs(out["attitude"].roll_deg) < 5 and out["battery"].voltage_v > 11
    assert out["mode"] == FlightMode.HOLD
    assert out["health"].is_local_position_ok
    assert abs(out["home"].latitude_deg - 47.397742) < 1e-3  # the default mission origin
    assert out["in_air"] and out["disarmed"] is False
    assert out["mission"] == out["mission_sent"]
    assert out["progress"].total == 3  # flown by the executor after MAVSDK's start_mission
