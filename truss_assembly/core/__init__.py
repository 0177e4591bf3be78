"""Pure numerical core (numpy/scipy only; importing rclpy here is a bug)."""
