"""Missions: MAVLink mission items, QGC mission files and the waypoint trajectory planner."""

from autopilot.mission.files import (
    Mission,
    MissionFileError,
    load_mission,
    load_plan,
    load_waypoints,
    save_mission,
    save_plan,
    save_waypoints,
)
from autopilot.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    SUPPORTED_COMMANDS,
    MissionItem,
    Rejection,
    validate_item,
)
from autopilot.mission.planner import Segment, WaypointTrajectory, plan_trajectory

__all__ = [
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_LOITER_TIME",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "SUPPORTED_COMMANDS",
    "Mission",
    "MissionFileError",
    "MissionItem",
    "Rejection",
    "Segment",
    "WaypointTrajectory",
    "load_mission",
    "load_plan",
    "load_waypoints",
    "plan_trajectory",
    "save_mission",
    "save_plan",
    "save_waypoints",
    "validate_item",
]
