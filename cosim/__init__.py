"""A co-simulation library for FMI 2.0 and 3.0 co-simulation units; it knows no arm.

Its inputs are FMUs, connections and start values.

Modules
-------
:mod:`cosim.master`
    ``Unit``, ``Connection``, ``System`` (structure, checked), ``CoSimulation``
    (execution, Gauss-Seidel or Jacobi) over FMPy, observers, timed events.
:mod:`cosim.description`
    FMU archives checked before extraction, model descriptions (the scalar view of an FMI 3.0 one).
:mod:`cosim.fmu`, :mod:`cosim.fmu3`
    ``FmuUnit``: one FMU instance by variable names, with its logged messages (FMI 2.0; FMI 3.0 registered).
:mod:`cosim.results`, :mod:`cosim.progress`
    Observers that record a run, result files (CSV, Parquet), the progress display.
:mod:`cosim.ssp`
    SSP 1.0 files of any system, written and read.
:mod:`cosim.native_exchange`, :mod:`cosim.native`
    The compiled stepping loop; what a native host (ecos, fmuCheck) needs.
:mod:`cosim.cli` (``python -m cosim``)
    The command line: its framework and the commands for any FMU; the layers above add theirs
    (``docs/architecture.md``).

May import: ``fmu_common.files``, ``fmu_common.toolchain``, ``fmu_common.xp``; no unit package, not ``arm_app``, not
``study``.
"""

from . import fmu3  # noqa: F401 - registers the FMI 3.0 unit class (cosim.fmu.FMI_KINDS)
