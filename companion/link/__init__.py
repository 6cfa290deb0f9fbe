"""MAVLink link layer: the Veg dialect, framing, transports and links."""
