"""The simulated vehicle: it owns the true state and nothing else (DESIGN.md, "The pieces").

It never imports ``autopilot``; it talks to it only through MAVLink (``mavlink_link``).
"""
