"""auv_formation."""
