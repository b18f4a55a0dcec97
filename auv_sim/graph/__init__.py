"""The ROS 2 runtime: the node processes (plant, recorder, replay; the controller, broadcaster
and guidance nodes live with their logic in :mod:`auv_control` and :mod:`auv_formation`),
the lockstep protocol they share, the DDS environment, the launcher of ``auv-etc run`` and
the plan behind the launch file. Imports rclpy (in the node modules); depends on
:mod:`auv_sim.bags` and the core, never the other way round."""
