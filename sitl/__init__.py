"""The launcher: runs the plant and the autopilot as two OS processes and reports the flight."""
