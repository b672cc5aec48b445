"""The rclpy nodes of the emulator: thin wrappers of the core (one executable each)."""
