"""Missions as ground stations see them: MAVLink mission items (``items``), QGroundControl
mission files (``files``) and the one store of the vehicle's mission and its current item."""
