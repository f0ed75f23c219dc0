"""The rclpy side that every node of the stack shares (the core package `impaired_loco` never imports rclpy)."""
