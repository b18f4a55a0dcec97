"""The leader-follower formation: the leader's broadcasts and each follower's guidance.

- :mod:`~auv_formation.broadcaster`: the leader's side of the acoustic link: the
  communication trigger (124)-(126) on its measured (or reference) velocity decides when a
  broadcast goes out;
- :mod:`~auv_formation.guidance`: a follower's reference from the last broadcast and its
  sonar fix of the leader: the slot (112)/(117), the LOS heading (113)-(116) or integral LOS,
  and the virtual-structure speeds (118)-(122), or the slot as a full reference;
- :mod:`~auv_formation.kernels`: those equations once, as plain functions;
- :mod:`~auv_formation.broadcaster_node`, :mod:`~auv_formation.guidance_node`: the ROS 2 nodes
  (``ros2 run auv_etc leader_broadcaster`` / ``follower_guidance``).

Pure logic never imports rclpy; only the ``*_node`` modules do.
"""
