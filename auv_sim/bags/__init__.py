"""Bag files and their analysis, without ROS: the rosbag2/MCAP layer (on the ``mcap`` and
``rosbags`` libraries), the CDR codecs of the graph's messages, a bag read back into a run
record, and ``auv-etc report``. Depends on the core only; never imports rclpy."""
