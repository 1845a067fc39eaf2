"""A co-simulation library for FMI 2.0 co-simulation units, and the scenarios of the arm.

What a user imports
-------------------
:mod:`cosim.master`
    ``Unit``, ``Connection``, ``System`` (structure, checked), ``CoSimulation``
    (execution, Gauss-Seidel or Jacobi) over FMPy.
:mod:`cosim.fmu`
    ``FmuUnit``: one FMU instance by variable names, with its logged messages.
:mod:`cosim.build`
    ``ensure_built()``: the project's FMUs, rebuilt when their sources change.
:mod:`cosim.scenarios`, :mod:`cosim.direct`, :mod:`cosim.systems`
    The experiments as data, their direct simulation (the reference of every
    co-simulation), and the same scenario as a system of FMUs or an SSP file.
:mod:`cosim.ssp`, :mod:`cosim.native`
    SSP 1.0 files; what a native host (ecos, fmuCheck) needs.

Layering: :mod:`cosim` imports the unit packages (``fmu_plant``,
``fmu_controller``, ``fmu_trajectory``, ``fmu_common``) and never :mod:`study`,
the paper's study, except in ``cosim/__main__.py``, the command line above both.
See ``examples/`` for scripts a user writes.
"""
