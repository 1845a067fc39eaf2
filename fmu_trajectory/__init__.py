"""The task-space references of the paper's experiments (exp1: a square on a conveyor; exp2: a lift).

``trajectory.py`` holds them as constant objects with a pure ``evaluate(t)``;
``parameters.py`` their parameter table; ``trajectory_fmi.py`` and
``task_trajectory_slave.py`` the TaskTrajectory FMU. May import ``fmu_common`` only,
so the FMU bundles no arm model.
"""
