"""Navigation: setpoints and the trajectories that produce them (trajectory files, waypoint
plans, reference filters)."""
