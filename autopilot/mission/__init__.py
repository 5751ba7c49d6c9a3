"""Missions as ground stations see them: MAVLink mission items (``items``), QGroundControl
mission files (``files``), the one store of the vehicle's mission and its current item
(``store``), and the conversion of items to local navigation targets (``targets``)."""
