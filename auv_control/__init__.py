"""auv_control."""
