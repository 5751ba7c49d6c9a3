"""Navigation: setpoints and the trajectories that produce them (trajectory files, waypoint
plans through local navigation targets, reference filters)."""
