"""Mission items -> navigation targets: the one place a mission's latitudes, longitudes,
altitude frames and MAVLink yaw parameters become paper-frame positions and yaws.

The commander converts the mission once, when it plans it; the planner sees only targets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from autopilot.mission.items import (
    AMSL_FRAMES,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    SPEED_DEFAULT,
    SPEED_NO_CHANGE,
    SPEED_TYPE_CLIMB,
    SPEED_TYPE_DESCENT,
    MissionItem,
    validate_item,
)
from autopilot.navigation.targets import (
    ChangeSpeed,
    Hold,
    Land,
    NavTarget,
    Return,
    SpeedKind,
    Takeoff,
    Waypoint,
)
from sitl.common.frames import Home, Vector3, yaw_from_mavlink_deg


def nav_targets(items: Sequence[MissionItem], home: Home) -> list[NavTarget]:
    """The targets that fly ``items`` (one each, same seq) in the frame whose origin is
    ``home``. Raises ValueError for an item that ``validate_item`` rejects."""
    return [nav_target(item, home) for item in items]


def nav_target(item: MissionItem, home: Home) -> NavTarget:
    """One item as a target; see ``autopilot.navigation.targets`` for what each one flies."""
    reason = validate_item(item)
    if reason is not None:
        raise ValueError(f"mission item {item.seq}: {reason}")
    seq, command = item.seq, item.command
    if command == MAV_CMD_NAV_TAKEOFF:
        return Takeoff(_altitude(item, home), _yaw(item), seq)
    if command == MAV_CMD_NAV_WAYPOINT:
        return Waypoint(_position(item, home), _yaw(item), item.param1, seq)
    if command == MAV_CMD_NAV_LOITER_TIME:
        # LOITER_TIME's param4 is a fixed-wing exit setting, not a yaw.
        return Waypoint(_position(item, home), None, item.param1, seq)
    if command == MAV_CMD_NAV_LAND:
        here = item.x == 0 and item.y == 0  # 0, 0 means "land where you are"
        over = None if here else _position(item, home, altitude=0.0)[:2]
        return Land(over, _yaw(item), seq)
    if command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return Return(seq)
    return _change_speed(item)  # validate_item accepts no other command


def _altitude(item: MissionItem, home: Home) -> float:
    """Item altitude above home."""
    return item.z - home.alt_m if item.frame in AMSL_FRAMES else item.z


def _position(item: MissionItem, home: Home, altitude: float | None = None) -> Vector3:
    """Item lat/lon at ``altitude`` above home (default: the item's), in the paper frame."""
    above_home = _altitude(item, home) if altitude is None else altitude
    return home.to_local(item.lat, item.lon, home.alt_m + above_home)


def _yaw(item: MissionItem) -> float | None:
    """Yaw param4 (degrees clockwise, NaN: none) as a paper-frame yaw."""
    return None if math.isnan(item.param4) else yaw_from_mavlink_deg(item.param4)


def _change_speed(item: MissionItem) -> ChangeSpeed | Hold:
    """DO_CHANGE_SPEED: param1 the speed type, param2 the speed (-1 no change, -2 default)."""
    if item.param2 == SPEED_NO_CHANGE:
        return Hold(0.0, item.seq)  # nothing changes; the item is still reached in its turn
    kind = {SPEED_TYPE_CLIMB: SpeedKind.CLIMB, SPEED_TYPE_DESCENT: SpeedKind.DESCENT}.get(
        int(item.param1), SpeedKind.CRUISE)  # air or ground speed: a multicopter's cruise
    speed = None if item.param2 == SPEED_DEFAULT else item.param2
    return ChangeSpeed(kind, speed, item.seq)
