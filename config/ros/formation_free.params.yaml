# Parameters of the free-running formation, in ROS 2's params format:
#   ros2 launch auv_etc formation_free.launch.py params_file:=<this file or a copy>
# Each node reads the scenario (its `scenario` parameter) and then these, which win.
# The keys are the scenario keys' dotted names; `ros2 param list /<node>` shows them all
# while it runs, and gains and thresholds can be set then (`ros2 param set`).
# The values below are formation_etc's own: change one to see it act.
leader_controller:
  ros__parameters:
    gains.k_u: 5.0
    actuator_trigger.C: [0.1, 0.1]

leader_broadcaster:
  ros__parameters:
    communication_trigger.A: [0.01, 0.005, 0.005]

follower_1_guidance:
  ros__parameters:
    formation.los.k_D1: 3.0
