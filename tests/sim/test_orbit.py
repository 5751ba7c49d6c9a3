"""MAV_CMD_DO_ORBIT through the real link to a vehicle on the shared simulation loop: the
vehicle flies to the circle and round it at the commanded radius and speed, clockwise for a
positive radius, facing the centre, within the flight envelope; ORBIT_EXECUTION_STATUS says
the orbit while it lasts; another mode command ends it; what cannot be flown is refused."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.commander.interface import Mode
from autopilot.navigation.orbit import (
    ORBIT_RADIUS_MAX,
    OrbitShape,
    OrbitTrajectory,
    YawBehaviour,
    feasible,
)
from autopilot.settings import FlightSettings
from sitl_common.quaternions import wrap_pi
from sitl_common.setpoints import hold
from tests.sim.inprocess import Flight
from tests.sim.test_gcs_commands import HOME, NAN, Station, long, yaw_of

RADIUS_TOLERANCE = 0.3  # m from the circle once on it
SPEED_TOLERANCE = 0.15  # m/s from the commanded speed


def orbit(radius: float, speed: float = NAN, yaw: float = NAN, lat: float = NAN,
          lon: float = NAN, alt: float = NAN) -> M.MAVLink_message:
    return long(M.MAV_CMD_DO_ORBIT, radius, speed, yaw, NAN, lat, lon, alt)


def test_orbit_circles_at_radius_and_speed(station: Station, flying: Flight) -> None:
    """A 6 m clockwise orbit at 2.5 m/s about a centre 10 m north, 12 m up: on the circle
    within 0.3 m, at 2.5 +- 0.15 m/s, clockwise seen from above, the front to the centre,
    tilt and setpoints within the envelope; status at its centre; Hold ends it."""
    north = HOME.lat_deg + math.degrees(10.0 / 6_378_137.0)
    msg = orbit(6.0, 2.5, 0, north, HOME.lon_deg, HOME.alt_m + 12.0)
    sent = station.wire(msg)  # COMMAND_LONG's float32 parameters: the centre as received
    result, texts_ = station.command(msg)
    assert result == M.MAV_RESULT_ACCEPTED, texts_
    assert flying.commander.mode is Mode.ORBIT
    flying.run(25)  # approach (about 5 m) and speed-up
    centre = (10.0, 0.0)
    for _ in range(20):  # a few seconds, sampled
        flying.run(0.5)
        x, y, z = flying.position
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(6.0,
                                                                         abs=RADIUS_TOLERANCE)
        assert z == pytest.approx(12.0, abs=RADIUS_TOLERANCE)
        assert flying.speed() == pytest.approx(2.5, abs=SPEED_TOLERANCE)
        vx, vy, _ = flying.plant.body.state.velocity
        assert (x - centre[0]) * vy - (y - centre[1]) * vx < 0.0  # NWU: clockwise from above
        to_centre = math.atan2(centre[1] - y, centre[0] - x)
        assert abs(wrap_pi(yaw_of(flying) - to_centre)) < math.radians(5)
    assert math.degrees(flying.max_tilt) < math.degrees(flying.commander.settings.tilt_max)
    status = station.handler.telemetry.build(M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS)
    assert status is not None and status.radius == pytest.approx(6.0)
    assert status.frame == M.MAV_FRAME_GLOBAL
    assert abs(status.x - sent.param5 * 1e7) <= 1 and abs(status.y - sent.param6 * 1e7) <= 1
    assert status.z == pytest.approx(HOME.alt_m + 12.0, abs=1e-3)
    assert flying.commander.set_mode(Mode.HOLD) is None
    assert station.handler.telemetry.build(M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS) is None
    flying.run(8)
    assert flying.speed() < 0.1


def test_orbit_streams_status_at_2_hz(station: Station, flying: Flight) -> None:
    """ORBIT_EXECUTION_STATUS is a default stream at 2 Hz (PX4's), sent only in Orbit; the
    HEARTBEAT says PX4's custom mode of orbit (POSCTL main mode, ORBIT sub mode), guided."""
    tele = station.handler.telemetry
    assert tele.intervals[M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS] == 0.5
    kinds = [m.get_type() for m in tele.due(0.0)]
    assert "ORBIT_EXECUTION_STATUS" not in kinds
    assert station.command(orbit(-3.0))[0] == M.MAV_RESULT_ACCEPTED
    beat = tele.build(M.MAVLINK_MSG_ID_HEARTBEAT)
    assert beat is not None and beat.custom_mode == (3 << 16) | (1 << 24)  # POSCTL / ORBIT
    assert beat.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
    assert not beat.base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED
    flying.run(0.1)
    tele.due(10.0)
    tele.due(10.0)  # caught up: the stream is next due at 10.5
    sent = [m for now in (10.25, 10.5, 10.75, 11.0, 11.25, 11.5) for m in tele.due(now)
            if m.get_type() == "ORBIT_EXECUTION_STATUS"]
    assert len(sent) == 3 and sent[0].radius == pytest.approx(-3.0)


def test_orbit_setpoints_keep_the_envelope() -> None:
    """The orbit's setpoints (approach, speed-up, circle), sampled every 10 ms: speed,
    horizontal acceleration and jerk per axis within the limits, the yaw rate within
    MPC_YAWRAUTO_MAX, and 10 m/s on 2 m lowered to keep v^2/r."""
    settings = FlightSettings()
    lim = settings.limits
    for radius, speed in ((2.0, 10.0), (8.0, 3.0), (-20.0, 10.0)):
        r, v = feasible(abs(radius), math.copysign(speed, radius), YawBehaviour.FRONT_TO_CENTRE,
                        lim)
        assert v * v / r <= 0.5 * lim.acc_hor + 1e-9 and abs(v) / r <= lim.yaw_rate + 1e-9
        shape = OrbitShape((5.0, -3.0, 12.0), r, v, YawBehaviour.FRONT_TO_CENTRE)
        trajectory = OrbitTrajectory(shape, hold((0.0, 0.0, 10.0), 0.0), settings)
        dt, prev = 0.01, None
        for k in range(6000):
            sp = trajectory.sample(k * dt)
            assert math.hypot(*sp.velocity[:2]) <= lim.speed_hor + 1e-9
            assert math.hypot(*sp.acceleration[:2]) <= lim.acc_hor + 1e-6
            assert abs(sp.yaw_rate) <= lim.yaw_rate + 1e-6
            if prev is not None:
                jerk = max(abs(a - b) / dt for a, b in zip(sp.acceleration, prev.acceleration,
                                                           strict=True))
                assert jerk <= lim.jerk * 1.01
            prev = sp
        x, y, z = trajectory.sample(500.0).position
        assert math.hypot(x - 5.0, y + 3.0) == pytest.approx(r) and z == 12.0


def test_orbit_refusals(station: Station, flying: Flight) -> None:
    """RC-controlled yaw, unknown yaw behaviours, radius 0 and negative speeds are refused with
    a reason; a radius past PX4's limit is clamped; on the ground orbit is refused."""
    for msg, words in ((orbit(5.0, 1.0, 4), "RC_CONTROLLED"), (orbit(5.0, 1.0, 7), "unknown"),
                       (orbit(0.0), "radius 0"), (orbit(5.0, -1.0), "negative"),
                       (orbit(5.0, math.inf), "speed")):
        result, texts_ = station.command(msg)
        assert result == M.MAV_RESULT_DENIED and any(words in t for t in texts_), texts_
        assert flying.commander.mode is Mode.HOLD
    assert station.command(orbit(5000.0, 1.0))[0] == M.MAV_RESULT_ACCEPTED
    assert flying.commander.status.orbit is not None
    assert flying.commander.status.orbit.radius == ORBIT_RADIUS_MAX
    ground = Flight()
    g = Station(ground)
    try:
        result, texts_ = g.command(orbit(5.0))
        assert result == M.MAV_RESULT_DENIED and any("not flying" in t for t in texts_), texts_
    finally:
        g.close()
