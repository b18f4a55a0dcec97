"""auv_sim."""
