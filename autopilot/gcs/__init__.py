"""The ground-station face of the autopilot (DESIGN.md, "The ground-station face"): a MAVLink
vehicle with PX4's identity that QGroundControl, MAVProxy and MAVSDK can see and drive.

``link`` owns the UDP sockets and the peers; the protocol handlers (parameters, missions,
commands, telemetry) each take messages with ``handle(msg, peer)`` and send through an
:class:`~autopilot.gcs.link.Outbox`.
"""
