"""The control of one vehicle: its reference, the chapter-4 controller, the triggers and the
estimators before them.

- :mod:`~auv_control.reference`: the desired trajectory (48), a virtual AUV driven by
  segments of (u_d, r_d), or a goal pose for point stabilization;
- :mod:`~auv_control.controller`: the controller of one vehicle (errors (49)-(53), the
  persistent excitation (57)-(59), the yaw and surge laws (60)-(72)) with its actuator
  trigger, stepped once a sample;
- :mod:`~auv_control.trigger`: the event triggers: the relative rule (97) on the actuators,
  the joint rule (124)-(126) on the leader's link, Girard's dynamic rules, periodic and
  continuous sampling;
- :mod:`~auv_control.current_observer` and :mod:`~auv_control.navigation`: a current
  observer with tracking in the water frame, and an extended Kalman filter on the odometry
  (and, for a follower, the leader's pose from its sonar);
- :mod:`~auv_control.kernels` and :mod:`~auv_control.estimator_kernels`: every equation once,
  as plain functions the scalar engine, the ROS nodes and the batched engine all call;
- :mod:`~auv_control.controller_node`: the ROS 2 node (``ros2 run auv_etc controller``), thin
  glue around :class:`~auv_control.controller.VehicleController`.

Pure logic never imports rclpy; only the ``*_node`` modules do.
"""
