"""State estimation: what the controller believes the vehicle is doing."""
