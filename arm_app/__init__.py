"""The arm's application on the generic co-simulation library: the scenarios, their wiring and direct and batched
simulation, the sweeps, and the arm's FMUs and their builds.

Modules
-------
:mod:`arm_app.scenarios`, :mod:`arm_app.mapping`
    The experiments as data (``build_scenario``, the ``--set`` names) and their FMU parameter values.
:mod:`arm_app.wiring`, :mod:`arm_app.systems`
    The closed loop's components, connections and result columns; a scenario as a :class:`cosim.master.System`
    of FMUs or an SSP file.
:mod:`arm_app.direct`, :mod:`arm_app.batch`
    The direct simulation (the reference of every co-simulation) and many cases at once on arrays.
:mod:`arm_app.sweep`, :mod:`arm_app.sweep_spec`, :mod:`arm_app.sweep_metrics`, :mod:`arm_app.sweep_worker`
    Parameter sweeps and Monte Carlo on Dask.
:mod:`arm_app.build`, :mod:`arm_app.build_c`, :mod:`arm_app.build_fmi3`
    The arm's FMUs (pythonfmu, C, FMI 3.0 C), rebuilt when their sources change.
:mod:`arm_app.commands`
    The arm's commands of ``python -m cosim`` (``run``, ``export-ssp``, ``sweep``, ``native-env``).

May import: ``fmu_common``, ``fmu_plant``, ``fmu_controller``, ``fmu_trajectory``, ``cosim``; never ``study``.
"""
