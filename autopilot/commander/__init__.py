"""The commander: arming, flight modes and which setpoint source the controller follows."""
