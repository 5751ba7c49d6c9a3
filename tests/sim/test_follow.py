"""Follow Me (FOLLOW_TARGET, FLW_TGT_* parameters) through the real command handler and link to
a vehicle on the shared simulation loop: the vehicle ends at FLW_TGT_DST, FLW_TGT_HT and the
FLW_TGT_FA angle from a moving target, facing it, within the flight envelope; a PARAM_SET acts
while following; a lost target is held beside; what cannot be read is dropped with a reason."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.commander.interface import Mode
from autopilot.navigation.follow import STALE_TIMEOUT, TargetEstimate, filter_gains
from sitl_common.quaternions import Vector3, wrap_pi
from tests.sim.inprocess import Flight
from tests.sim.test_gcs_commands import HOME, Station, texts, yaw_of

POS, VEL = 1, 2  # est_capabilities bits
RATE = 5.0  # Hz of FOLLOW_TARGET messages (MAVSDK sends 1 Hz; QGroundControl more)
DISTANCE_TOLERANCE = 0.5  # m from FLW_TGT_DST / FLW_TGT_HT behind a target at a steady speed
ANGLE_TOLERANCE = math.radians(6.0)  # from the commanded angle round the target
YAW_TOLERANCE = math.radians(8.0)  # from the bearing to the target


def target_message(position: Vector3, velocity: Vector3 = (0.0, 0.0, 0.0),
                   capabilities: int = POS | VEL) -> M.MAVLink_message:
    """FOLLOW_TARGET for a paper-frame position and velocity (sent as lat/lon/AMSL, NED)."""
    lat, lon, alt = HOME.to_geodetic(position)
    return M.MAVLink_follow_target_message(
        0, capabilities, round(lat * 1e7), round(lon * 1e7), alt,
        [velocity[0], -velocity[1], -velocity[2]], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0],
        [0, 0, 0], 0)


def send(station: Station, msg: M.MAVLink_message) -> list[str]:
    station.handler.handle_follow_target(station.wire(msg), station.flight.commander.t)
    return texts(station.replies())


def walk(station: Station, start: Vector3, velocity: Vector3, seconds: float,
         capabilities: int = POS | VEL) -> Vector3:
    """A target walking from ``start`` at ``velocity`` for ``seconds``, said at RATE; where
    it ends."""
    f, p = station.flight, list(start)
    for _ in range(round(seconds * RATE)):
        send(station, target_message((p[0], p[1], p[2]), velocity, capabilities))
        f.run(1.0 / RATE)
        p = [p[i] + velocity[i] / RATE for i in range(3)]
    return (p[0], p[1], p[2])


def relative(f: Flight, target: Vector3) -> tuple[float, float, float]:
    """Distance, bearing (paper frame, from the target to the vehicle) and height above home."""
    x, y, z = f.position
    return math.hypot(x - target[0], y - target[1]), math.atan2(y - target[1],
                                                                x - target[0]), z


def test_follows_behind_a_walking_target(station: Station, flying: Flight) -> None:
    """PX4's defaults but the distance (FLW_TGT_FA 180: behind; FLW_TGT_HT 8 m): a target
    walking east at 2 m/s is followed 6 m behind (west of it), 8 m up, facing it; the
    setpoints keep the envelope; HEARTBEAT says AUTO / FOLLOW_TARGET."""
    flying.set_params(FLW_TGT_DST=6.0)
    c = flying.commander
    assert c.set_mode(Mode.FOLLOW) is None and c.mode is Mode.FOLLOW
    beat = station.handler.telemetry.build(M.MAVLINK_MSG_ID_HEARTBEAT)
    assert beat is not None and beat.custom_mode == (4 << 16) | (8 << 24)
    assert beat.base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED
    east = (0.0, -2.0, 0.0)  # NWU
    end = walk(station, (5.0, 0.0, 0.0), east, 25.0)
    for _ in range(10):
        end = walk(station, end, east, 1.0)
        distance, bearing, height = relative(flying, end)
        assert distance == pytest.approx(6.0, abs=DISTANCE_TOLERANCE)
        assert height == pytest.approx(8.0, abs=DISTANCE_TOLERANCE)
        assert abs(wrap_pi(bearing - math.pi / 2)) < ANGLE_TOLERANCE  # west of it: behind
        x, y, _ = flying.position
        assert abs(wrap_pi(yaw_of(flying) - math.atan2(end[1] - y, end[0] - x))) < YAW_TOLERANCE
    assert flying.max_tilt < c.settings.tilt_max


def test_follow_angle_and_distance_set_while_following(station: Station,
                                                       flying: Flight) -> None:
    """FLW_TGT_FA 90 (the target's right) and FLW_TGT_DST 4, set by PARAM_SET's table while
    following a target walking north: the vehicle goes round to its right (east) at 4 m, and
    the 3D height mode puts it FLW_TGT_HT above the target's altitude."""
    c = flying.commander
    assert c.set_mode(Mode.FOLLOW) is None
    north = (1.5, 0.0, 0.0)
    end = walk(station, (0.0, 0.0, 2.0), north, 10.0)
    flying.set_params(FLW_TGT_FA=90.0, FLW_TGT_DST=4.0, FLW_TGT_ALT_M=2, FLW_TGT_HT=9.0)
    end = walk(station, end, north, 20.0)
    for _ in range(8):
        end = walk(station, end, north, 1.0)
        distance, bearing, height = relative(flying, end)
        assert distance == pytest.approx(4.0, abs=DISTANCE_TOLERANCE)
        assert abs(wrap_pi(bearing + math.pi / 2)) < ANGLE_TOLERANCE  # east (NWU -y): right
        assert height == pytest.approx(11.0, abs=DISTANCE_TOLERANCE)


def test_a_target_faster_than_the_envelope_is_not_kept_up_with(station: Station,
                                                                flying: Flight) -> None:
    """A target at 20 m/s: the vehicle flies at most MPC_XY_VEL_MAX, within the tilt limit."""
    flying.set_params(MPC_XY_VEL_MAX=8.0)
    c = flying.commander
    assert c.set_mode(Mode.FOLLOW) is None
    peak = 0.0
    end: Vector3 = (5.0, 0.0, 0.0)
    for _ in range(15):
        end = walk(station, end, (20.0, 0.0, 0.0), 1.0)
        peak = max(peak, flying.speed())
    assert 7.0 < peak < 8.0 * 1.05
    assert flying.max_tilt < c.settings.tilt_max
    assert math.hypot(flying.position[0] - end[0], flying.position[1] - end[1]) > 50.0


def test_a_lost_target_is_held_beside(station: Station, flying: Flight) -> None:
    """Messages stop: the target estimate moves on for STALE_TIMEOUT, then stops (PX4's
    stale estimator), the vehicle comes to rest beside it and Follow says the target is lost;
    a new message moves it again."""
    c = flying.commander
    assert c.set_mode(Mode.FOLLOW) is None
    end = walk(station, (5.0, 0.0, 0.0), (0.0, 2.0, 0.0), 15.0)  # west
    flying.run(STALE_TIMEOUT + 6.0)
    assert flying.speed() < 0.1 and c.mode is Mode.FOLLOW
    assert flying.texts("Follow target lost")
    stopped = (end[0], end[1] + 2.0 * (STALE_TIMEOUT - 1.0 / RATE), 0.0)  # estimate stopped
    distance, _, _ = relative(flying, stopped)
    assert distance == pytest.approx(c.settings.follow_distance, abs=DISTANCE_TOLERANCE)
    held = flying.position
    flying.run(3.0)
    assert math.dist(held, flying.position) < 0.1
    walk(station, (30.0, 20.0, 0.0), (0.0, 0.0, 0.0), 15.0)
    distance, _, _ = relative(flying, (30.0, 20.0, 0.0))
    assert distance == pytest.approx(c.settings.follow_distance, abs=DISTANCE_TOLERANCE)


def test_follow_target_checked_at_the_door(station: Station, flying: Flight) -> None:
    """No POS bit, a latitude off the globe, a NaN altitude or velocity, a target beyond
    GF_MAX_HOR_DIST: dropped with a reason, the target estimate unchanged."""
    estimate = flying.commander.navigator.follow_target
    good = target_message((5.0, 0.0, 0.0))
    bad_lat = target_message((5.0, 0.0, 0.0))
    bad_lat.lat = 95 * 10**7
    nan_alt = target_message((5.0, 0.0, 0.0))
    nan_alt.alt = math.nan
    nan_vel = target_message((5.0, 0.0, 0.0), (math.nan, 0.0, 0.0))
    flying.set_params(GF_MAX_HOR_DIST=100.0)
    for msg, words in ((target_message((5.0, 0.0, 0.0), capabilities=VEL), "POS bit"),
                       (bad_lat, "latitude"), (nan_alt, "altitude"), (nan_vel, "velocity"),
                       (target_message((150.0, 0.0, 0.0)), "GF_MAX_HOR_DIST")):
        said = send(station, msg)
        assert any(words in t for t in said), (words, said)
        assert estimate.position is None
    assert send(station, good) == []
    assert estimate.position is not None


def test_the_flown_height_is_held_to_gf_max_ver_dist(station: Station, flying: Flight) -> None:
    """GF_MAX_VER_DIST bounds where the vehicle flies, FLW_TGT_HT above home (mode 0) or
    above the target (FLW_TGT_ALT_M 2), as offboard targets are bounded."""
    estimate = flying.commander.navigator.follow_target
    flying.set_params(GF_MAX_VER_DIST=20.0, FLW_TGT_HT=10.0, FLW_TGT_ALT_M=2)
    said = send(station, target_message((5.0, 0.0, 15.0)))  # 25 m flown
    assert any("GF_MAX_VER_DIST" in t for t in said), said
    assert estimate.position is None
    flying.set_params(FLW_TGT_ALT_M=0)  # the same target, 10 m flown
    assert send(station, target_message((5.0, 0.0, 15.0))) == []
    assert estimate.position is not None


def test_follow_is_refused_on_the_ground() -> None:
    ground = Flight()
    assert ground.commander.set_mode(Mode.FOLLOW) == "not flying (take off first)"
    assert ground.commander.mode is Mode.HOLD


def test_the_estimate_filters_with_flw_tgt_rs() -> None:
    """alpha = 1 - RS (PX4's gain), and a target at constant velocity is tracked without lag
    from positions alone; a lower RS converges faster."""
    assert filter_gains(0.1)[0] == pytest.approx(0.9)
    assert filter_gains(0.0) == filter_gains(0.1)  # PX4 clamps RS to [0.1, 1]
    errors = []
    for rs in (0.1, 0.5):
        e = TargetEstimate()
        for k in range(40):
            t = 0.5 * k
            e.measure(t, (3.0 * t, 1.0, 0.0), None, rs)
        errors.append(abs(e.at(20.0)[0] - 60.0))
        assert e.velocity[0] == pytest.approx(3.0, abs=0.05)
    assert errors[0] < 0.01 and errors[1] < 0.5


def test_a_geofence_breach_ends_follow_me(station: Station, flying: Flight) -> None:
    """In front of a target walking north (FLW_TGT_FA 0) the vehicle crosses GF_MAX_HOR_DIST
    before the target does: GF_ACTION 2 (hold) ends Follow Me, as any breach ends a mode."""
    flying.set_params(FLW_TGT_FA=0.0, GF_MAX_HOR_DIST=30.0)
    c = flying.commander
    assert c.set_mode(Mode.FOLLOW) is None
    walk(station, (0.0, 0.0, 0.0), (2.0, 0.0, 0.0), 20.0)
    assert c.mode is Mode.HOLD and flying.texts("Geofence breached")
    assert math.hypot(*flying.position[:2]) < 30.0 + 5.0
