"""rclpy adapters around the core's blocks: parameters in, messages in and out, no equations."""
