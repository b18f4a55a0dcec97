"""Design studies: sweeps over scenario keys, periodic baselines at equal cost, Pareto fronts.

``spec``      the study definition (``--grid``/``--random`` or a YAML study file) and its points;
``runner``    runs points in batches (in-process, local processes or Dask) through an engine;
``table``     the tidy table of results, one row a run, written as runs finish;
``baseline``  the periodic run at the same message and actuator-update budget;
``plots``     the Pareto figures;
``combinations`` the matrix of the control options and the rule a combination holds by.

``auv-etc sweep`` (:mod:`~auv_sim.study.sweep`) and ``auv-etc study plot``
(:mod:`~auv_sim.study.plots`) drive them.
"""
