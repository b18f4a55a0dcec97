"""auv_etc's simulation core and its two outer layers.

- the core, here: the AUV model (``model``), scenarios (``scenario``), the in-process engine
  (``engine``), run records and summaries (``record``, ``summary``), plots, export, the
  graph's plan as plain data (``graph_plan``) and the ``auv-etc`` command line (``cli``);
- :mod:`auv_sim.bags`: bag files and their analysis, without ROS;
- :mod:`auv_sim.graph`: the ROS 2 runtime (nodes, launcher, replay).

Dependencies run one way: graph -> bags -> core. The controller and the formation logic
are :mod:`auv_control` and :mod:`auv_formation`.
"""
