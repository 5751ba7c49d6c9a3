"""The autopilot: HSMO observers, the CNDI position loop and the CNTSM attitude loop of
Zhao et al. (2020), flying setpoints from a trajectory.

It sees the vehicle only through MAVLink messages from the plant and never imports ``plant``.
"""
